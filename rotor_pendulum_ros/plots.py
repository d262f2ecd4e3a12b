"""PNG figures (matplotlib, Agg backend: no display needed)."""
from __future__ import annotations

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fan_plot(fan, path, title="Fan diagram", per_rev=range(1, 9), operating_points=None):
    """Campbell diagram: tracked natural frequencies and the N/rev lines."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
    W = fan.rotor_speeds
    colors = {"F": "tab:blue", "C": "tab:green", "T": "tab:red"}
    seen = set()
    for f, lab, pm in zip(fan.frequencies, fan.labels, fan.pendulum_mode):
        name = {"F": "flap (F)", "C": "chord (C)", "T": "torsion (T)"}[lab]
        if pm:
            name = "pendulum mode (PM)"
        kw = dict(color=colors[lab], lw=1.8, ls="--" if pm else "-")
        ax.plot(W, f, marker="o", ms=2.5, label=None if name in seen else name, **kw)
        seen.add(name)
    top = fan.max_frequency
    Wmax = float(np.max(W)) if W.size else 1.0
    for n in per_rev:
        ax.plot([0, Wmax], [0, n * Wmax], color="0.6", lw=0.8, ls=":")
        if n * Wmax <= top:
            ax.text(Wmax, n * Wmax, f" {n}/rev", va="center", fontsize=8, color="0.4")
        else:
            ax.text(top / n, top, f"{n}/rev", ha="center", va="bottom", fontsize=8, color="0.4")
    if operating_points is not None:
        Wp, wp = operating_points
        ax.plot(Wp, wp, "k.", ms=3, alpha=0.5, label="operating points")
    ax.set_xlim(0, Wmax * 1.08)
    ax.set_ylim(0, top)
    ax.set_xlabel("rotor speed Ω [rad/s]")
    ax.set_ylabel("natural frequency ω [rad/s]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
