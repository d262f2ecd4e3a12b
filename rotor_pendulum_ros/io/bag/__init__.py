"""rosbag2 bags: a folder with MCAP files and ``metadata.yaml`` (ROS 2 Jazzy, version 9).

``bag.metadata``: metadata.yaml; ``bag.writer``: writing; ``bag.reader``: reading past
damage; ``bag.recovery``: reindexing a cut or damaged recording.

Writing (:class:`BagWriter`, used by the node's recorder, replay and reindex) goes through
``mcap.writer.Writer``: profile ``ros2``, channels with message encoding ``cdr`` and the
``offered_qos_profiles`` the publishers offer, schemas ``pkg/msg/Type`` with encoding
``ros2msg`` (text and type hash from :mod:`.msgdefs`), zstd chunks, the summary with
statistics and a ``rosbag2`` metadata record; ``metadata.yaml`` is written when the file
is finished.  A background flush finishes the chunk in progress every ``flush_period``
seconds, so a process killed without warning loses at most the messages of the last period.

Reading (:class:`BagReader`, used by replay, reindex and the campaign) takes every file of
the bag and yields its messages in log-time order, reading past damage:

* the records are located by their 9-byte headers (opcode, length) and parsed by the
  ``mcap`` library (``StreamReader`` on the record's bytes; chunks decompressed and their
  CRCs checked by ``mcap.stream_reader.breakup_chunk``);
* a record that cannot be valid (opcode 0 -- a zero-filled region -- or a reserved opcode,
  a length running past the file, a chunk whose header does not add up or whose CRC fails)
  is skipped: the reader resynchronises on the next chunk the summary's chunk index lists,
  else on the next chunk that is plausible and whose CRC checks, and records what it
  skipped (file, byte range, the messages lost where the chunk's message index tells);
* identical messages (same topic, log and publish time, sequence and bytes: a duplicated
  chunk, a file listed twice) are yielded once and counted;
* anything unreadable is a warning, never the end of the other files.

Memory is bounded by the chunks that overlap in time (one or two), not by the bag's length.
"""

from .errors import BagError
from .metadata import rosbag2_metadata, write_metadata
from .reader import BagMessage, BagReader, Skipped, bag_files
from .recovery import reindex
from .writer import BagWriter, McapFileWriter

__all__ = [
    "BagError",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "McapFileWriter",
    "Skipped",
    "bag_files",
    "reindex",
    "rosbag2_metadata",
    "write_metadata",
]
