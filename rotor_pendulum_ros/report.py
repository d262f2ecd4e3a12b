"""``rotor-pendulum report CONFIG --out DIR``: the paper reproduction and the figures.

Writes ``DIR/report.md`` with Table 1 (natural frequencies of the four columns) and
Table 2 (root forces of the three rows) -- paper, ours, difference -- and the figures of
CONFIG: Campbell diagram, frequency-determinant plot (the paper's Fig. 4: poles marked),
frequency response of the five root forces with and without the absorbers.
"""

from __future__ import annotations

from dataclasses import replace
import os
import shutil
import tempfile

import numpy as np

from .core import system_for
from .io.safe import create, make_folder, publish
from .config import flat_parameters, config_from_parameters, paper
from .core.fan import fan_diagram
from .core.modes import modal_analysis
from .core.response import response_for
from . import plots


def _case(name):
    return config_from_parameters(flat_parameters(paper.cases()[name]), source=name)


def table1_markdown():
    lines = ["## Table 1: natural frequencies at 360 rpm [rad/s]", ""]
    for name, (expected, labels, pm) in paper.TABLE1.items():
        res = modal_analysis(system_for(_case(name)), 450.0)
        lines += [
            f"### {name}",
            "",
            "| mode | paper | label | ours | label | PM | difference |",
            "|---|---|---|---|---|---|---|",
        ]
        for i, m in enumerate(res.modes):
            p = expected[i] if i < len(expected) else float("nan")
            lab = labels[i] if i < len(labels) else "-"
            diff = 100.0 * (m.frequency - p) / p
            lines.append(
                f"| {i + 1} | {p:.2f} | {lab} | {m.frequency:.2f} | {m.label} | "
                f"{'PM' if m.pendulum_mode else ''} | {diff:+.2f} % |"
            )
        for a, v in res.pendulum_frequencies.items():
            p1 = "-" if v["omega_p1"] is None else f"{v['omega_p1']:.2f}"
            lines.append("")
            lines.append(
                f"uncoupled pendulum frequencies (eq. 8): omega_p1 = {p1}, omega_p2 = "
                f"{v['omega_p2']:.2f} rad/s (paper: 124.08, 129.68)"
            )
        lines.append("")
    return "\n".join(lines)


def table2_markdown():
    lines = [
        "## Table 2: root forces, 4/rev tip load l_z = 2224 N, real parts",
        "",
        "| case | | m_x N m | m_z N m | m_y N m | v_y N | v_z N |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, ref in paper.TABLE2.items():
        ours = response_for(_case(name)).root_vector()[0]
        lines.append(f"| {name} | paper | " + " | ".join(f"{v:.1f}" for v in ref) + " |")
        lines.append("| | ours | " + " | ".join(f"{v.real:.1f}" for v in ours) + " |")
        lines.append("| | ours, magnitude | " + " | ".join(f"{abs(v):.1f}" for v in ours) + " |")
        lines.append(
            "| | difference | "
            + " | ".join(f"{100 * (o.real - r) / abs(r):+.1f} %" for o, r in zip(ours, ref))
            + " |"
        )
    lines += [
        "",
        "The blade row reproduces to 0.3 %; the pendulum rows are differences of large "
        "numbers (see docs/cli.md).",
    ]
    return "\n".join(lines)


def write_report(config, out_dir, source="config", force=False):
    """Write ``report.md`` and its figures into ``out_dir``: made in a private folder and
    moved in over nothing, or (``force``) over the report's own earlier files unchanged
    (``io.safe``).  Returns {what: path}."""
    make_folder(out_dir)
    stage = tempfile.mkdtemp(prefix=".report-", dir=out_dir)
    try:
        staged = _write(config, stage, source)
        names = {k: os.path.basename(v) for k, v in staged.items()}
        publish(out_dir, {n: os.path.join(stage, n) for n in names.values()}, "report", force)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return {k: os.path.join(out_dir, n) for k, n in names.items()}


def _write(config, out_dir, source):
    files = {}
    W = config.rotor_speed
    top = config.max_frequency
    fan = fan_diagram(config.blade, config.absorbers, np.linspace(0.0, max(1.2 * W, 1.0), 25), top)
    files["campbell"] = plots.fan_plot(
        fan, os.path.join(out_dir, "campbell.png"), title=f"Fan diagram — {source}"
    )
    files["determinant"] = plots.determinant_plot(
        system_for(config),
        os.path.join(out_dir, "determinant.png"),
        title=f"Frequency determinant (Fig. 4) — {source}",
    )
    if not config.loads.empty:
        w = np.linspace(max(0.05 * top, 1.0), top, 1200)
        res = response_for(config, w)
        bare = response_for(replace(config, absorbers=[]), w) if config.absorbers else None
        files["frequency_response"] = plots.response_plot(
            res,
            os.path.join(out_dir, "frequency_response.png"),
            bare=bare,
            title=f"Root loads — {source}",
        )
    md = [
        "# rotor_pendulum_ros: reproduction of Murthy & Hammond (1981)",
        "",
        table1_markdown(),
        table2_markdown(),
        "",
        "## Figures",
        "",
    ]
    for k, v in files.items():
        md.append(f"![{k}]({os.path.basename(v)})")
    path = os.path.join(out_dir, "report.md")
    with create(path) as fh:
        fh.write("\n".join(md) + "\n")
    files["report"] = path
    return files
