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


ROOT_LABELS = {"m_x": "m_x torsion [N m]", "m_z": "m_z in-plane bending [N m]",
               "m_y": "m_y out-of-plane bending [N m]", "v_y": "v_y in-plane shear [N]",
               "v_z": "v_z out-of-plane shear [N]"}


def response_plot(res, path, bare=None, title="Root loads", natural=None):
    """Magnitudes of the five root loads over frequency, with and without the absorber."""
    plt = _pyplot()
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), dpi=110, sharex=True)
    w = res.frequencies
    for ax, key in zip(axes, ROOT_LABELS):
        ax.semilogy(w, np.abs(res.root_loads[key]), color="tab:blue", lw=1.5, label="with absorbers")
        if bare is not None:
            ax.semilogy(bare.frequencies, np.abs(bare.root_loads[key]), color="0.5", lw=1.0,
                        ls="--", label="blade alone")
        if res.rotor_speed > 0:
            for n in range(1, int(w.max() / res.rotor_speed) + 1):
                if w.min() <= n * res.rotor_speed <= w.max():
                    ax.axvline(n * res.rotor_speed, color="0.85", lw=0.8, zorder=0)
        ax.set_ylabel(ROOT_LABELS[key], fontsize=8)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(f"{title} (Ω = {res.rotor_speed:.2f} rad/s; grey lines: N/rev)")
    axes[-1].set_xlabel("excitation frequency ω [rad/s]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
