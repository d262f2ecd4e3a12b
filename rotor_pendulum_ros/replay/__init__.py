"""Replay a bag through the estimator: the node's outputs, a CSV, plots and a summary.

``rotor-pendulum replay IN [--config CONFIG] --out OUTDIR [--topics ...] [--force] [--json]``

IN is a rosbag2 folder (metadata.yaml + MCAP files) or a bare ``.mcap`` from any recorder.
Its messages go through the node's session in log-time order (``replay.run``); the
outputs are the node's topics in an output bag, ``replay.csv`` (``replay.writers``), the
plots and ``summary.json`` (``replay.summary``).  Which topic plays which role:
``replay.topics``; what replay may write where: ``replay.folder``.
"""

from .errors import ReplayError
from .folder import check_output, inside, prepare_output
from .run import replay
from .summary import ReplaySummary, print_summary
from .topics import resolve_topics

__all__ = [
    "ReplayError",
    "ReplaySummary",
    "check_output",
    "inside",
    "prepare_output",
    "print_summary",
    "replay",
    "resolve_topics",
]
