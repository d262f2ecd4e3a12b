"""Bags on the mcap library: what we write is read by validating readers; what we read
survives damage.  The damaged bags are written by ``mcap.writer.Writer`` itself (small
chunks), then damaged byte-wise; expected counts come from the library's own index of the
undamaged file, not from our reader."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.io import cdr
from rotor_pendulum_ros.io.bag import BagReader, BagWriter
from rotor_pendulum_ros.io.msgdefs import JOINT_STATE, WRENCH_STAMPED, message_definition
from rotor_pendulum_ros.replay import replay
from rotor_pendulum_ros.contract import offered

from helpers import ROOT, paper_config
from helpers import run
from helpers import read_bag as rosbags_read

T0 = 1_000_000_000


def _library_file(
    path,
    n=400,
    chunk_size=1024,
    compression="zstd",
    twice=False,
    prefix="",
    encoding="cdr",
    speeds=None,
):
    """An MCAP written by the mcap library: n rotor speeds (10 ms apart) and a load every
    fourth; ``twice`` writes every message twice."""
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}[
        compression
    ]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=comp)
        w.start(profile="ros2")
        sj = w.register_schema(
            name=JOINT_STATE, encoding="ros2msg", data=message_definition(JOINT_STATE).encode()
        )
        sw = w.register_schema(
            name=WRENCH_STAMPED,
            encoding="ros2msg",
            data=message_definition(WRENCH_STAMPED).encode(),
        )
        cj = w.register_channel(
            topic=f"{prefix}/rotor_speed", message_encoding=encoding, schema_id=sj
        )
        cw = w.register_channel(
            topic=f"{prefix}/harmonic_load", message_encoding=encoding, schema_id=sw
        )
        for k in range(n):
            t = T0 + k * 10_000_000
            W = 30.0 + 0.01 * k if speeds is None else speeds[k]
            msgs = [(cj, cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [W]), t)]
            if k % 4 == 1:
                msgs.append((cw, cdr.encode_wrench_stamped(t + 1, "", (0.0, 50.0, 2000.0)), t + 1))
            for _ in range(2 if twice else 1):
                for cid, data, tt in msgs:
                    w.add_message(
                        channel_id=cid, log_time=tt, publish_time=tt, data=data, sequence=k
                    )
        w.finish()
    return path


def _library_chunks(path):
    """(chunk index, message count) of every chunk, from the mcap library's summary."""
    from mcap.reader import make_reader
    from mcap.stream_reader import breakup_chunk
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader
    import io

    data = open(path, "rb").read()
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    out = []
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        raw = data[ci.chunk_start_offset: ci.chunk_start_offset + ci.chunk_length]
        chunk = next(
            iter(StreamReader(io.BytesIO(raw), skip_magic=True, emit_chunks=True).records)
        )
        assert isinstance(chunk, Chunk)
        out.append((ci, sum(isinstance(r, Message) for r in breakup_chunk(chunk))))
    return out


def _count(path):
    r = BagReader(path)
    n = sum(1 for _ in r.messages())
    r.close()
    return n, r


def test_writer_output_read_by_validating_readers(tmp_path):
    """BagWriter (mcap.writer.Writer underneath): CRC-validating seeking and streaming
    readers of the mcap library, mcap_ros2's decoder and rosbags all read every message."""
    from mcap.reader import NonSeekingReader, SeekingReader
    from mcap_ros2.decoder import DecoderFactory

    n = 3000
    with BagWriter(tmp_path / "b", name="b", chunk_size=8192, flush_period=None) as w:
        w.add_topic("/rotor_speed", JOINT_STATE, offered("rotor_speed"))
        w.add_topic("/root_loads/real", WRENCH_STAMPED, offered("root_loads/real"))
        for k in range(n):
            t = T0 + k
            w.write(
                "/rotor_speed", cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [k * 0.01]), t
            )
            w.write(
                "/root_loads/real", cdr.encode_wrench_stamped(t, "blade_root", (0.0, k, 2.0)), t
            )
    path = tmp_path / "b" / "b_0.mcap"
    for Reader in (SeekingReader, NonSeekingReader):
        with open(path, "rb") as fh:
            got = [m for _, _, m in Reader(fh, validate_crcs=True).iter_messages()]
        assert len(got) == 2 * n
    with open(path, "rb") as fh:
        r = SeekingReader(fh, decoder_factories=[DecoderFactory()])
        first = next(r.iter_decoded_messages(topics=["/root_loads/real"]))
        assert (
            first.decoded_message.header.frame_id == "blade_root"
            and first.decoded_message.wrench.force.z == 2.0
        )
        summ = r.get_summary()
        assert summ.statistics.message_count == 2 * n and len(summ.chunk_indexes) > 3
    bag = rosbags_read(tmp_path / "b")
    assert len(bag["/rotor_speed"]) == n and bag["/root_loads/real"][-1].wrench.force.y == n - 1
    meta = (tmp_path / "b" / "metadata.yaml").read_text()
    assert (
        "RIHS01_" in meta and "depth: 10" in meta and "best_effort" in meta
    )  # the QoS table's profiles


@pytest.mark.parametrize("chunk_size", [1, 700, 4096, 1 << 20])
@pytest.mark.parametrize("compression", ["zstd", ""])
def test_batched_rows_are_the_bytes_of_the_library_writing_each_message(
    tmp_path, monkeypatch, chunk_size, compression
):
    """``write_rows`` lays out a batch's Message records itself (one numpy array) instead
    of calling ``mcap.writer.Writer.add_message`` per message: the file must be the one the
    library writes message by message, byte for byte (records, chunk boundaries -- which
    fall inside rows at these chunk sizes, one message a chunk at 1 byte --, message
    indexes, statistics, summary), with single messages, a flush and sequences that wrap
    at 2^32 between the batches; and the batches must not have gone through add_message."""
    from mcap.writer import Writer
    from rotor_pendulum_ros.io.bag.writer import McapFileWriter

    calls = []
    add = Writer.add_message

    def counted(self, *a, **k):
        calls.append(1)
        return add(self, *a, **k)

    monkeypatch.setattr(Writer, "add_message", counted)
    rng = np.random.default_rng(7)
    topics = ["/rotor_speed", "/root_loads/real", "/pendulum_deflection/real"]
    types = [JOINT_STATE, WRENCH_STAMPED, JOINT_STATE]
    batches = []
    for b in range(4):
        n = 23 + 5 * b
        T = T0 + 1000 * b + 7 * np.arange(n) - (np.arange(n) % 3)  # not monotonic
        batches.append((T, [rng.integers(0, 256, (n, 40 + 24 * i), dtype=np.uint8)
                            for i in range(3)]))

    def write(path, rows):
        w = McapFileWriter(path, compression=compression, chunk_size=chunk_size,
                           flush_period=None)
        for t, mt in zip(topics, types):
            w.add_topic(t, mt, offered("rotor_speed"))
        w._counts[topics[2]] = 2**32 - 40  # the sequence wraps within the batches
        w.write(topics[1], b"first", T0 - 5)
        for b, (T, pays) in enumerate(batches):
            if rows:
                assert w.write_rows(topics, pays, T)
            else:
                for j in range(T.size):
                    for t, p in zip(topics, pays):
                        w.write(t, bytes(p[j]), int(T[j]))
            w.write(topics[0], b"single", T0 + 3)
            if b == 1:
                w.flush()
        w.close()
        return (tmp_path / path).read_bytes()

    one_by_one = write(tmp_path / "each.mcap", False)
    calls.clear()
    batched = write(tmp_path / "rows.mcap", True)
    assert len(calls) == 1 + len(batches)  # only the single messages
    assert batched == one_by_one


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_reader_reads_library_files(tmp_path, compression):
    p = _library_file(tmp_path / "a.mcap", compression=compression)
    r = BagReader(p)
    msgs = list(r.messages())
    assert len(msgs) == 400 + 100 and r.warnings == [] and r.skipped == []
    assert [m.log_time for m in msgs] == sorted(m.log_time for m in msgs)
    assert cdr.decode_joint_state(msgs[-1].data)["velocity"] == [30.0 + 0.01 * 399]


@pytest.mark.process
def test_flipped_crc_bit_loses_only_that_chunk(tmp_path):
    src = _library_file(tmp_path / "a.mcap")
    chunks = _library_chunks(src)
    ci0, n0 = chunks[0]
    data = bytearray(open(src, "rb").read())
    data[ci0.chunk_start_offset + 9 + 24] ^= 0x01  # a bit of chunk 0's uncompressed CRC
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    n, r = _count(bad)
    assert n == 500 - n0 and len(r.skipped) == 1
    s = r.skipped[0]
    assert s.start == ci0.chunk_start_offset and s.messages == n0 and "crc" in s.reason.lower()
    # replay: exit 0, every other chunk computed, the skipped range in the summary
    p = run("replay", str(bad), "--out", str(tmp_path / "o"), "--json", "--no-plots", check_rc=0)
    out = json.loads(p.stdout)
    assert sum(out["messages_read"].values()) == 500 - n0
    assert any(
        f"bytes {ci0.chunk_start_offset}-" in w and f"{n0} message(s) lost" in w
        for w in out["warnings"]
    )


def test_zeroed_chunk_loses_only_that_chunk(tmp_path):
    src = _library_file(tmp_path / "a.mcap")
    chunks = _library_chunks(src)
    ci, nk = chunks[len(chunks) // 2]
    data = bytearray(open(src, "rb").read())
    data[ci.chunk_start_offset: ci.chunk_start_offset + ci.chunk_length] = bytes(ci.chunk_length)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    n, r = _count(bad)
    assert n == 500 - nk
    assert len(r.skipped) == 1 and r.skipped[0].messages == nk and "zero" in r.skipped[0].reason


def test_zero_filled_region_is_never_taken_for_records(tmp_path):
    """900 zero bytes (100 x 9: 100 'empty records' to a naive reader) between two chunks,
    and 90 zeros inside another chunk: both reported; nothing silent."""
    src = _library_file(tmp_path / "a.mcap")
    chunks = _library_chunks(src)
    ci, _ = chunks[3]
    cj, nj = chunks[6]
    data = open(src, "rb").read()
    a = cj.chunk_start_offset + cj.chunk_length - 120  # inside the compressed records
    data = data[:a] + bytes(90) + data[a + 90:]
    b = ci.chunk_start_offset + ci.chunk_length + ci.message_index_length
    data = data[:b] + bytes(900) + data[b:]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data)
    n, r = _count(bad)
    assert n == 500 - nj
    reasons = [s.reason for s in r.skipped]
    assert any("zero-filled" in x for x in reasons) and any(
        "chunk cannot be read" in x for x in reasons
    )
    inserted = [s for s in r.skipped if s.start == b]
    assert inserted and inserted[0].end == b + 900


def test_duplicates_are_read_once_and_counted(tmp_path):
    src = _library_file(tmp_path / "a.mcap")
    chunks = _library_chunks(src)
    ci, nk = chunks[2]
    data = open(src, "rb").read()
    seg = data[ci.chunk_start_offset: ci.chunk_start_offset + ci.chunk_length]
    at = ci.chunk_start_offset + ci.chunk_length + ci.message_index_length
    dup = tmp_path / "dup.mcap"
    dup.write_bytes(data[:at] + seg + data[at:])
    n, r = _count(dup)
    assert n == 500 and r.duplicates == nk
    twice = _library_file(tmp_path / "twice.mcap", twice=True)
    n, r = _count(twice)
    assert n == 500 and r.duplicates == 500
    # a file listed twice in metadata.yaml: replay computes each input once
    folder = tmp_path / "bag"
    folder.mkdir()
    _library_file(folder / "x.mcap")
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  relative_file_paths: [x.mcap, x.mcap]\n"
    )
    s = replay(
        folder, Estimator(paper_config("paper_table2_spherical")), tmp_path / "o", plots=False
    )
    assert s.computed == 500 and any("listed more than once" in w for w in s.warnings)


@pytest.mark.process
def test_every_file_of_a_bag_is_read(tmp_path):
    """A two-file bag whose first file is broken: the second is read whole."""
    folder = tmp_path / "bag"
    folder.mkdir()
    (folder / "a_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 500)
    _library_file(folder / "a_1.mcap")
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  relative_file_paths: [a_0.mcap, a_1.mcap]\n"
    )
    p = run(
        "replay", str(folder), "--out", str(tmp_path / "o"), "--json", "--no-plots", check_rc=0
    )
    out = json.loads(p.stdout)
    assert sum(out["messages_read"].values()) == 500 and any(
        "a_0.mcap: bytes 8-" in w for w in out["warnings"]
    )


@pytest.mark.process
@pytest.mark.slow
def test_foreign_encoding_fifo_and_bad_metadata_are_one_line(tmp_path):
    js = _library_file(tmp_path / "json.mcap", encoding="json")
    s = replay(js, Estimator(paper_config("paper_table2_spherical")), tmp_path / "o1", plots=False)
    assert s.computed == 0 and s.rejected == 500 and any("not cdr" in w for w in s.warnings)
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    p = run("replay", str(fifo), "--out", str(tmp_path / "o2"))  # a FIFO never blocks it
    assert p.returncode == 2 and "not a regular file" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    folder = tmp_path / "bag"
    folder.mkdir()
    _library_file(folder / "x.mcap")
    for text in (
        "rosbag2_bagfile_information: [\n  - {",
        "a: &x [*x, *x]\n",
        "- " * 3000 + "x\n",
        "rosbag2_bagfile_information:\n  relative_file_paths: [../../etc/passwd]\n",
    ):
        (folder / "metadata.yaml").write_text(text)
        p = run("replay", str(folder), "--out", str(tmp_path / "o3"))
        assert p.returncode == 2 and "metadata.yaml" in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr


@pytest.mark.process
@pytest.mark.slow
def test_replay_never_deletes_or_overwrites(tmp_path):
    cfg = paper_config("paper_table2_spherical")
    out = tmp_path / "out"
    inside = out / "bag"
    inside.mkdir(parents=True)
    src = _library_file(inside / "x.mcap")
    before = src.read_bytes()
    p = run("replay", str(src), "--out", str(out))
    assert (
        p.returncode == 2
        and "holds the input" in p.stderr
        and len(p.stderr.strip().splitlines()) == 1
    )
    assert src.read_bytes() == before and sorted(os.listdir(inside)) == ["x.mcap"]
    # a second run over replay's own outputs: refused without --force, replaced with it
    good = _library_file(tmp_path / "in.mcap")
    o2 = tmp_path / "o2"
    replay(good, Estimator(cfg), o2, plots=False)
    keep = o2 / "notes.txt"
    keep.write_text("mine")
    p = run("replay", str(good), "--out", str(o2))
    assert p.returncode == 2 and "never overwrites" in p.stderr
    run("replay", str(good), "--out", str(o2), "--force", "--no-plots", check_rc=0)
    assert keep.read_text() == "mine"  # not replay's: untouched
    (o2 / "bag" / "mine.txt").write_text("x")
    p = run("replay", str(good), "--out", str(o2), "--force")
    assert p.returncode == 2 and "did not write" in p.stderr and (o2 / "bag" / "mine.txt").exists()


def test_far_future_stamp_does_not_freeze_the_speed(tmp_path):
    """One rotor speed stamped 2^31 - 1 s: rejected as a fault; every later speed taken."""
    from mcap.writer import Writer

    path = tmp_path / "f.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1024)
        w.start(profile="ros2")
        sid = w.register_schema(
            name=JOINT_STATE, encoding="ros2msg", data=message_definition(JOINT_STATE).encode()
        )
        cid = w.register_channel(topic="/rotor_speed", message_encoding="cdr", schema_id=sid)
        for k in range(100):
            t = T0 + k * 10_000_000
            stamp = (2**31 - 1) * 1_000_000_000 if k == 10 else t
            w.add_message(
                channel_id=cid,
                log_time=t,
                publish_time=t,
                data=cdr.encode_joint_state(stamp, "", ["main_rotor"], [0.0], [30.0 + k * 0.01]),
            )
        w.finish()
    cfg = paper_config("paper_table2_spherical")
    s = replay(path, Estimator(cfg), tmp_path / "o", plots=False)
    assert s.rejections == {"rotor_speed": 1} and s.computed == 99


@pytest.mark.process
def test_namespaced_bag_found_by_type(tmp_path):
    cfg = paper_config("paper_table2_spherical")
    p = _library_file(tmp_path / "ns.mcap", prefix="/rotor1")
    s = replay(p, Estimator(cfg), tmp_path / "o", plots=False)
    assert s.topics == {
        "rotor_speed": "/rotor1/rotor_speed",
        "harmonic_load": "/rotor1/harmonic_load",
    }
    assert s.computed == 500
    # two blades in one bag: the roles are ambiguous; the error names the topics and --topics
    from mcap.writer import Writer

    two = tmp_path / "two.mcap"
    with open(two, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema(
            name=JOINT_STATE, encoding="ros2msg", data=message_definition(JOINT_STATE).encode()
        )
        for ns in ("/rotor1", "/rotor2"):
            c = w.register_channel(
                topic=f"{ns}/rotor_speed", message_encoding="cdr", schema_id=sid
            )
            w.add_message(
                channel_id=c,
                log_time=T0,
                publish_time=T0,
                data=cdr.encode_joint_state(T0, "", ["main_rotor"], [0.0], [30.0]),
            )
        w.finish()
    p = run("replay", str(two), "--out", str(tmp_path / "o2"))
    assert (
        p.returncode == 2
        and "/rotor1/rotor_speed" in p.stderr
        and "--topics rotor_speed=" in p.stderr
    )
    run(
        "replay",
        str(two),
        "--out",
        str(tmp_path / "o3"),
        "--topics",
        "rotor_speed=/rotor2/rotor_speed",
        "--no-plots",
        check_rc=0,
    )


KILLED_WRITER = textwrap.dedent("""
    import sys
    from rotor_pendulum_ros.io import cdr
    from rotor_pendulum_ros.io.bag import BagWriter
    from rotor_pendulum_ros.contract import offered
    w = BagWriter(sys.argv[1], name="rec", flush_period=None)
    w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", offered("rotor_speed"))
    k = 0
    while True:
        t = 1_000_000_000 + k * 1_000_000
        msg = cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [k * 1e-3])
        w.write("/rotor_speed", msg, t)
        k += 1
        if k % 100 == 0:
            w.flush()  # what the flush thread does every flush_period
            print(k, flush=True)
""")


@pytest.mark.process
@pytest.mark.slow
def test_killed_recording_is_reindexed_for_standard_tools(tmp_path):
    """SIGKILL while recording: no summary, no metadata.yaml; ``reindex`` makes a finalised
    file and metadata.yaml that rosbags reads, with every message up to the last flush
    (the writer says how many it has flushed) before the kill."""
    bag = tmp_path / "rec"
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(bag)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    flushed = 0
    while flushed < 1500:  # 15 flushes, then the kill comes while it writes more
        flushed = int(proc.stdout.readline())
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (bag / "metadata.yaml").exists()
    original = (bag / "rec_0.mcap").read_bytes()
    with pytest.raises(Exception):
        rosbags_read(bag)  # what a standard tool makes of it
    p = run("reindex", str(bag), "--json", check_rc=0)
    rep = json.loads(p.stdout)
    assert (bag / "rec_0.mcap").read_bytes() == original  # the user's file untouched
    msgs = rosbags_read(bag)["/rotor_speed"]
    # every message flushed before the kill is recovered (what was written after the last
    # flush may be lost)
    assert flushed <= len(msgs) and len(msgs) == rep["messages"]
    v = [m.velocity[0] for m in msgs]
    assert v == sorted(v) and v[0] == 0.0
    p = run("reindex", str(bag))
    assert p.returncode == 2 and "exists" in p.stderr  # never over the new metadata


def test_cdr_decoders_on_hostile_bytes():
    """Truncations, flipped bytes and huge counts of valid messages: a CdrError or a
    decoded message, never another exception or a huge allocation; valid messages from
    rosbags' serialiser decode to their fields."""
    import random
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    JS = ts.types[JOINT_STATE]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    rng = random.Random(5)
    for _ in range(300):
        k = rng.randrange(0, 4)
        names = ["".join(rng.choice("ab_/") for _ in range(rng.randrange(0, 9))) for _ in range(k)]
        vals = [
            np.array([rng.uniform(-1e6, 1e6) for _ in range(rng.randrange(0, 4))])
            for _ in range(3)
        ]
        msg = JS(
            header=Header(
                stamp=Time(sec=rng.randrange(0, 2**31), nanosec=rng.randrange(0, 10**9)),
                frame_id=rng.choice(["", "hub", "blade_root"]),
            ),
            name=names,
            position=vals[0],
            velocity=vals[1],
            effort=vals[2],
        )
        raw = bytes(ts.serialize_cdr(msg, JOINT_STATE))
        d = cdr.decode_joint_state(raw)
        assert (
            d["name"] == names
            and d["velocity"] == list(vals[1])
            and d["frame_id"] == msg.header.frame_id
        )
        for _ in range(10):
            bad = bytearray(raw)
            how = rng.random()
            if how < 0.4:
                bad = bad[: rng.randrange(0, len(bad))]
            elif how < 0.8:
                for _ in range(rng.randrange(1, 4)):
                    bad[rng.randrange(0, len(bad))] = rng.randrange(256)
            else:  # a count of 2^32 - 1 where a length is
                p = rng.randrange(4, max(5, len(bad) - 4))
                bad[p: p + 4] = b"\xff\xff\xff\xff"
            for dec in (
                cdr.decode_joint_state,
                cdr.decode_wrench_stamped,
                cdr.decode_diagnostic_array,
            ):
                try:
                    dec(bytes(bad))
                except cdr.CdrError:
                    pass


# -- bombs and memory ----------------------------------------------------------------------
def _one_time_bag(path, sizes, compression="zstd", good=20):
    """One message per entry of ``sizes`` (bytes of zeros after a valid JointState), all at
    one log time and each in a chunk of its own (a message that fills a chunk closes it),
    then ``good`` ordinary rotor speeds after it (sequence numbers from 0; the big ones
    from ``good``)."""
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}[compression]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 16, compression=comp)
        w.start(profile="ros2")
        sj = w.register_schema(
            name=JOINT_STATE, encoding="ros2msg", data=message_definition(JOINT_STATE).encode()
        )
        cj = w.register_channel(topic="/rotor_speed", message_encoding="cdr", schema_id=sj)
        head = cdr.encode_joint_state(T0, "", ["main_rotor"], [0.0], [30.0])
        for k, n in enumerate(sizes):
            w.add_message(channel_id=cj, log_time=T0, publish_time=T0, sequence=good + k,
                          data=head + b"\0" * n)
        for k in range(good):
            t = T0 + (k + 1) * 10_000_000
            w.add_message(channel_id=cj, log_time=t, publish_time=t, sequence=k,
                          data=cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [30.0]))
        w.finish()
    return path


def _peak(fn):
    import tracemalloc

    tracemalloc.start()
    try:
        out = fn()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_a_compression_bomb_is_skipped_not_decompressed(tmp_path):
    """Three zstd chunks of 80 MB of zeros each (a 12 KB file) at one log time: each is
    skipped and reported with its size (more than MAX_CHUNK_BYTES, 64 MB), the ordinary
    messages are read, and the reader's peak allocation stays below one chunk's limit
    (eight 200 MB chunks took replay to 1.9 GB peak RSS)."""
    from rotor_pendulum_ros.io.bag import reader as R

    p = _one_time_bag(str(tmp_path / "bomb.mcap"), [80 << 20] * 3)
    assert os.path.getsize(p) < 100_000

    def read():
        with BagReader(p) as r:
            return [m.sequence for m in r.messages()], list(r.skipped)

    (seqs, skipped), peak = _peak(read)
    assert seqs == list(range(20))
    assert len(skipped) == 3 and all("more than the reader decompresses" in s.reason
                                     for s in skipped)
    assert peak < R.MAX_CHUNK_BYTES, f"{peak / 1e6:.0f} MB"


def test_an_lz4_chunk_that_understates_its_size_is_damage_not_a_bomb(tmp_path):
    """An lz4 chunk whose header declares 64 bytes but whose frame holds 4 MB of zeros:
    decompressed to at most 65 bytes and reported (the mcap library decompresses lz4 whole,
    whatever the header says); the messages of other chunks are read."""
    import struct

    p = _one_time_bag(str(tmp_path / "lz4.mcap"), [4 << 20], compression="lz4")
    raw = bytearray(open(p, "rb").read())
    # the big chunk: the first chunk record (after the magic and the header); its
    # uncompressed size at 9 + 16 from its start
    with BagReader(p) as r:
        r.scan()
        start = min(ref.start for ref in r._refs)  # the test's own probe of the layout
    struct.pack_into("<Q", raw, start + 9 + 16, 64)
    open(p, "wb").write(bytes(raw))
    with BagReader(p) as r:
        seqs = [m.sequence for m in r.messages()]
        reasons = [s.reason for s in r.skipped]
    assert seqs == list(range(20))
    assert len(reasons) == 1 and "not the 64 its header declares" in reasons[0], reasons


def test_an_oversized_message_is_skipped_and_counted(tmp_path):
    """A 2 MB "JointState" among ordinary ones (within the chunk limit): skipped, counted
    and named in the warnings; every ordinary message read."""
    p = _one_time_bag(str(tmp_path / "big.mcap"), [2 << 20])
    with BagReader(p) as r:
        seqs = [m.sequence for m in r.messages()]
        assert r.oversized == {"/rotor_speed": 1}
        assert any("larger than" in w for w in r.warnings)
    assert seqs == list(range(20))


def test_overlapping_chunks_are_held_within_the_budget(tmp_path, monkeypatch):
    """Chunks that all overlap in time (every log time equal): with the reader's hold
    budget set to 4 KB, every message is still read exactly once and the warning says the
    order is the best the budget allows (the heap held the whole bag: 614 MB against 200 MB
    for a sorted bag of the same size)."""
    from rotor_pendulum_ros.io.bag import reader as R

    monkeypatch.setattr(R, "MAX_HELD_BYTES", 4096)
    p = _one_time_bag(str(tmp_path / "same.mcap"), [70_000] * 50, good=0)
    with BagReader(p) as r:
        seqs = [m.sequence for m in r.messages()]
        assert any("overlap in time beyond" in w for w in r.warnings), r.warnings
    assert sorted(seqs) == list(range(50))


def _sim_loop_bag(path, loops=3, n=200, clock=True):
    """A simulation run ``loops`` times from 7000 s (sim time): each loop 200 rotor speeds
    10 ms apart and a load every fourth, stamped in sim time, with the sim clock on
    /clock; log times (the recorder's wall clock) always forward."""
    from mcap.writer import CompressionType, Writer

    from rotor_pendulum_ros.io.msgdefs import CLOCK

    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=4096, compression=CompressionType.ZSTD)
        w.start(profile="ros2")
        defs = {}
        for name in (JOINT_STATE, WRENCH_STAMPED, CLOCK):
            text = message_definition(name).encode()
            defs[name] = w.register_schema(name=name, encoding="ros2msg", data=text)
        cj = w.register_channel("/rotor_speed", "cdr", defs[JOINT_STATE])
        cw = w.register_channel("/harmonic_load", "cdr", defs[WRENCH_STAMPED])
        cc = w.register_channel("/clock", "cdr", defs[CLOCK])
        log = T0
        for loop in range(loops):
            for k in range(n):
                sim = 7_000_000_000_000 + k * 10_000_000
                log += 10_000_000
                if clock:
                    w.add_message(cc, log_time=log, publish_time=log, data=cdr.encode_clock(sim))
                js = cdr.encode_joint_state(sim, "", ["main_rotor"], [0.0], [30.0 + 0.01 * k])
                w.add_message(cj, log_time=log + 1, publish_time=log + 1, data=js)
                if k % 4 == 1:
                    ws = cdr.encode_wrench_stamped(sim + 1, "", (0.0, 50.0, 2000.0))
                    w.add_message(cw, log_time=log + 2, publish_time=log + 2, data=ws)
        w.finish()
    return path


def test_a_sim_time_loop_is_replayed_as_the_node_serves_it(tmp_path):
    """A bag of a simulation run three times (its /clock and stamps go back 7002 -> 7000 s
    twice, the log time forward): replay takes the bag's /clock as the rules' clock, as the
    node with use_sim_time does, so every input of the three loops is taken (it rejected
    loops 2 and 3 as stale: 398 of 600 rotor speeds) and it says the clock went back twice.
    Without /clock the stamps going back are stale, as for a node on the wall clock."""
    est = Estimator(paper_config("paper_table2_spherical"))
    s = replay(_sim_loop_bag(str(tmp_path / "loop.mcap")), est, str(tmp_path / "out"),
               plots=False)
    assert s.rejected == 0, s.rejections
    rows = open(tmp_path / "out" / "replay.csv").read().splitlines()[1:]
    assert len(rows) == 3 * 250  # every input (the config's load serves before the first)
    assert any("went back 2 time(s)" in w for w in s.warnings), s.warnings
    bare = replay(_sim_loop_bag(str(tmp_path / "bare.mcap"), clock=False), est,
                  str(tmp_path / "out_bare"), plots=False)
    assert bare.rejections.get("rotor_speed", 0) >= 2 * 199, bare.rejections


def test_the_clock_codec_is_rosbags():
    """encode_clock / decode_clock against rosbags' Jazzy type store (an independent CDR
    implementation): the same bytes both ways."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    for ns in (0, 1, 7_000_123_456_789, 2**31 * 1_000_000_000 - 1):
        ours = cdr.encode_clock(ns)
        m = ts.deserialize_cdr(ours, "rosgraph_msgs/msg/Clock")
        assert m.clock.sec * 1_000_000_000 + m.clock.nanosec == ns
        assert bytes(ts.serialize_cdr(m, "rosgraph_msgs/msg/Clock")) == ours
        assert cdr.decode_clock(ours) == ns
    with pytest.raises(cdr.CdrError):
        cdr.decode_clock(b"\x00\x01\x00\x00\x01")


def test_the_frozen_definitions_are_the_type_stores():
    """The four types the project writes are kept as rosbags' Jazzy type store gives them
    (schema text and RIHS01 hash, byte for byte): a rosbags release that changes them
    fails here (paste ``python -m rotor_pendulum_ros.io.msgdefs`` over FROZEN)."""
    from rotor_pendulum_ros.io import msgdefs

    assert msgdefs.store_table() == msgdefs.FROZEN
    for name in msgdefs.FROZEN:
        assert msgdefs.message_definition(name) == msgdefs.store_definition(name)
        assert msgdefs.type_hash(name) == msgdefs.store_hash(name)


def test_writing_the_projects_types_does_not_build_the_type_store(tmp_path):
    """A bag of the project's types is written without building rosbags' type store (it
    imports every distribution's tables: 0.25-0.3 s of a small replay); another type
    still gets its definition from the store."""
    code = textwrap.dedent(
        f"""
        import sys
        from rotor_pendulum_ros.io.bag import BagWriter
        from rotor_pendulum_ros.io import msgdefs
        from rotor_pendulum_ros.contract import offered
        w = BagWriter({str(tmp_path / "bag.mcap")!r})
        for i, t in enumerate(msgdefs.FROZEN):
            w.add_topic(f"/t{{i}}", t, offered("rotor_speed"))
        w.close()
        print("ros2_jazzy" in " ".join(sys.modules))
        print(msgdefs.message_definition("std_msgs/msg/Float64").strip())
        print("ros2_jazzy" in " ".join(sys.modules))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout.split("\n")
    assert out[:3] == ["False", "float64 data", "True"]
