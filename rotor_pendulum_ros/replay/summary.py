"""What a replay reports: the summary (``summary.json``, ``--json``) and its printed form."""

from __future__ import annotations

from dataclasses import dataclass, field
import sys
from typing import TextIO


@dataclass
class ReplaySummary:
    input: str
    output: str
    topics: dict
    messages_read: dict
    computed: int
    rejected: int
    rejections: dict
    peak_root_loads: dict
    seconds: float
    throughput_msgs_per_s: float
    duplicates: int = 0
    warnings: list = field(default_factory=list)
    error: str | None = None
    files: dict = field(default_factory=dict)
    #: {order: {load: {"abs", "time_s"}}} of the further blade orders (harmonic_orders)
    peak_root_loads_by_order: dict = field(default_factory=dict)
    #: {fixed-frame order: {F_x ... M_z: {"abs", "time_s"}}} of the hub loads
    peak_hub_loads: dict = field(default_factory=dict)
    #: virtual sensing on measured_root_loads: identifications, inconsistent, min_p_value
    sensing: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def print_summary(s: ReplaySummary, stream: TextIO = sys.stdout) -> None:
    o = stream
    o.write(f"replay of {s.input} -> {s.output}\n")
    o.write(f"  topics: {', '.join(f'{k} = {v}' for k, v in s.topics.items())}\n")
    o.write(
        f"  messages read: {', '.join(f'{k} {v}' for k, v in s.messages_read.items()) or 'none'}\n"
    )
    o.write(
        f"  computed: {s.computed}; rejected: {s.rejected}"
        + (f" ({', '.join(f'{k}: {v}' for k, v in s.rejections.items())})" if s.rejections else "")
        + "\n"
    )
    for k, v in s.peak_root_loads.items():
        if v["time_s"] is not None:
            unit = "N m" if k.startswith("m") else "N"
            o.write(f"  peak |{k}| = {v['abs']:.1f} {unit} at t = {v['time_s']:.3f} s\n")
    for k, peaks in s.peak_root_loads_by_order.items():
        cells = [f"|{nm}| {v['abs']:.1f}" for nm, v in peaks.items() if v["time_s"] is not None]
        if cells:
            o.write(f"  order {k} peaks: {', '.join(cells)} (N m, N)\n")
    for n, peaks in s.peak_hub_loads.items():
        cells = [f"|{c}| {v['abs']:.1f}" for c, v in peaks.items() if v["time_s"] is not None]
        if cells:
            o.write(f"  hub {n}/rev peaks: {', '.join(cells)} (N, N m)\n")
    o.write(f"  {s.seconds:.2f} s ({s.throughput_msgs_per_s:.0f} input messages/s)\n")
    for w in s.warnings:
        o.write(f"  WARNING: {w}\n")
    if s.error:
        o.write(f"  INCOMPLETE INPUT: {s.error}\n")
    for k, v in s.files.items():
        o.write(f"  {k}: {v}\n")
