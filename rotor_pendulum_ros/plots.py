"""PNG figures (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def warm() -> None:
    """Import matplotlib with its Agg backend and draw a small figure with a log axis (what
    a process that will draw does first: the import about 0.6-0.9 s on the 2-core VM, the
    first figure's fonts and its tick labels' mathtext parser 0.15 s more)."""
    import io

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(2, 2), dpi=20)
    ax.semilogy([0.0, 1.0], [1.0, 1e3], label="Ω")
    ax.set_xlabel("t [s]")
    ax.legend()
    _save(fig, io.BytesIO(), plt, left=0.0, right=0.0, top=0.0, bottom=0.0)


def _save(fig, path, plt, left=0.9, right=0.25, top=0.45, bottom=0.6, hspace=0.25):
    """Fixed margins in inches, then the PNG: tight_layout measured every tick label
    (0.3-0.7 s a figure, more than drawing it); these fit the labels the figures use.  A
    log axis keeps its decades and no minor ticks (eight a decade, each a tick object to
    lay out, most of a multi-panel figure's drawing)."""
    from matplotlib.ticker import NullLocator

    for ax in fig.axes:
        if ax.get_yscale() == "log":
            ax.yaxis.set_minor_locator(NullLocator())
    w, h = fig.get_size_inches()
    fig.subplots_adjust(
        left=left / w, right=1.0 - right / w, top=1.0 - top / h, bottom=bottom / h,
        hspace=hspace,
    )
    fig.savefig(path)
    plt.close(fig)
    return path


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
    _campbell_frame(ax, float(np.max(W)) if W.size else 1.0, fan.max_frequency, title,
                    per_rev, operating_points)
    return _save(fig, path, plt)


def _campbell_frame(ax, Wmax, top, title, per_rev, operating_points=None):
    """A Campbell diagram's N/rev lines, operating points, axes and legend."""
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


ROOT_LABELS = {
    "m_x": "m_x torsion [N m]",
    "m_z": "m_z in-plane bending [N m]",
    "m_y": "m_y out-of-plane bending [N m]",
    "v_y": "v_y in-plane shear [N]",
    "v_z": "v_z out-of-plane shear [N]",
}


def response_plot(res, path, bare=None, title="Root loads", natural=None):
    """Magnitudes of the five root loads over frequency, with and without the absorber."""
    plt = _pyplot()
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), dpi=110, sharex=True)
    w = res.frequencies
    for ax, key in zip(axes, ROOT_LABELS):
        ax.semilogy(
            w, np.abs(res.root_loads[key]), color="tab:blue", lw=1.5, label="with absorbers"
        )
        if bare is not None:
            ax.semilogy(
                bare.frequencies,
                np.abs(bare.root_loads[key]),
                color="0.5",
                lw=1.0,
                ls="--",
                label="blade alone",
            )
        if res.rotor_speed > 0:
            for n in range(1, int(w.max() / res.rotor_speed) + 1):
                if w.min() <= n * res.rotor_speed <= w.max():
                    ax.axvline(n * res.rotor_speed, color="0.85", lw=0.8, zorder=0)
        ax.set_ylabel(ROOT_LABELS[key], fontsize=8)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(f"{title} (Ω = {res.rotor_speed:.2f} rad/s; grey lines: N/rev)")
    axes[-1].set_xlabel("excitation frequency ω [rad/s]")
    return _save(fig, path, plt)


#: decades below a panel's peak that a replay's amplitude panels show (near rest the
#: loads fall towards zero: an axis down to the 1e-12 floor leaves the resonances' peaks
#: a sliver)
REPLAY_DECADES = 6.0


def replay_plot(t, W, mags, path):
    """Root-load magnitudes over bag time [s from the first output], with the rotor speed:
    the three moments in one panel, the two shears in another, each down to
    REPLAY_DECADES below its peak; ``mags`` (n, 5) in the order m_x, m_z, m_y, v_y, v_z (a
    max-preserving decimation of a long replay shows the envelope).  Grouped so: a panel's
    ticks are most of a figure's drawing."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), dpi=110, sharex=True)
    axes[0].plot(t, W, color="k", lw=1.2)
    axes[0].set_ylabel("Ω [rad/s]")
    keys = ("m_x", "m_z", "m_y", "v_y", "v_z")
    colours = {"m_x": "tab:purple", "m_z": "tab:blue", "m_y": "tab:orange",
               "v_y": "tab:blue", "v_z": "tab:orange"}
    for ax, group, unit in ((axes[1], ("m_x", "m_z", "m_y"), "N m"),
                            (axes[2], ("v_y", "v_z"), "N")):
        peak = 0.0
        for key in group:
            y = np.maximum(mags[:, keys.index(key)], 1e-12)
            peak = max(peak, float(np.max(y, initial=0.0)))
            ax.semilogy(t, y, color=colours[key], lw=1.0, label=ROOT_LABELS[key])
        if peak > 0.0 and np.isfinite(peak):
            ax.set_ylim(peak * 10.0**-REPLAY_DECADES, peak * 3.0)
        ax.set_ylabel(f"root {'moments' if unit == 'N m' else 'shears'} [{unit}]")
        ax.legend(fontsize=7, loc="lower right")
        ax.grid(alpha=0.3)
    axes[0].grid(alpha=0.3)
    axes[0].set_title("Replay: rotor speed and root-load amplitudes")
    axes[-1].set_xlabel("bag time [s]")
    return _save(fig, path, plt)


def hub_replay_plot(t, W, mags, orders, blades, path):
    """Hub-load amplitudes over bag time: for each fixed-frame order n (``orders``) the
    force and the moment components (``mags`` (n_rows, 6 len(orders)) in the order F_x,
    F_y, F_z, M_x, M_y, M_z per order), with the rotor speed on top."""
    plt = _pyplot()
    rows = 1 + 2 * len(orders)
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.0 + 2.2 * (rows - 1)), dpi=110, sharex=True)
    axes[0].plot(t, W, color="k", lw=1.2)
    axes[0].set_ylabel("Ω [rad/s]")
    axes[0].grid(alpha=0.3)
    colours = ("tab:blue", "tab:orange", "tab:green")
    for i, n in enumerate(orders):
        for j, (what, unit) in enumerate((("F", "N"), ("M", "N m"))):
            ax = axes[1 + 2 * i + j]
            for c, axis in enumerate("xyz"):
                ax.semilogy(
                    t,
                    np.maximum(mags[:, 6 * i + 3 * j + c], 1e-12),
                    color=colours[c],
                    lw=1.0,
                    label=f"{what}_{axis}",
                )
            ax.set_ylabel(f"{n}/rev |{what}| [{unit}]", fontsize=7)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(
        f"Replay: hub loads of {blades} blades (hub frame: x aft, y starboard, z up)"
    )
    axes[-1].set_xlabel("bag time [s]")
    return _save(fig, path, plt)


#: the fewest distinct rotor speeds of a replay's own natural frequencies that make its
#: Campbell diagram (fewer: a fan diagram is made for it)
CAMPBELL_MIN_SPEEDS = 8


def campbell_operating_plot(config, W, w, path, count=16, fan=None, modal=None):
    """Campbell diagram over the bag's speed range with its operating points (Omega, omega)
    and the excitation line omega(Omega).  ``fan``: a fan diagram of the same rotor already
    made (a campaign's), drawn when it covers the operating points; ``config``: the
    rotor's ``RotorConfig``; else ``modal``: the
    natural frequencies the replay computed, (speeds, frequencies, labels, pendulum flags),
    one entry per mode and speed, drawn as they are when they cover the operating speeds
    (CAMPBELL_MIN_SPEEDS distinct speeds or more, from within a twentieth of the range of
    the lowest to the highest) and the band (the config's reaches the excitation);
    otherwise a fan of ``count`` speeds is made here (a modal analysis at each)."""
    from .core.fan import fan_diagram

    W, w = np.asarray(W, dtype=float), np.asarray(w, dtype=float)
    cfg = config
    top = max(cfg.max_frequency, 1.1 * float(w.max()))
    hi = max(float(W.max()), 1e-3)
    covers = (
        fan is not None
        and fan.rotor_speeds.size > 1
        and float(np.max(fan.rotor_speeds)) >= hi
        and fan.max_frequency >= float(w.max())
    )
    title = "Campbell diagram with the bag's operating points"
    if not covers and modal is not None and cfg.max_frequency >= float(w.max()):
        speeds = np.asarray(modal[0], dtype=float)
        lo = float(W.min())
        if (
            np.unique(speeds).size >= CAMPBELL_MIN_SPEEDS
            and speeds.min() <= lo + 0.05 * (hi - lo)
            and speeds.max() >= hi - 0.05 * (hi - lo)
        ):
            return _campbell_points(modal, cfg.max_frequency, path, title, (W, w))
    if not covers:
        fan = fan_diagram(cfg.blade, cfg.absorbers, np.linspace(0.0, hi * 1.05, count), top)
    return fan_plot(fan, path, title=title, operating_points=(W, w))


def _campbell_points(modal, top, path, title, operating_points, per_rev=range(1, 9)):
    """The Campbell diagram of a replay's own natural frequencies: a marker per mode and
    speed (colour its label, open for a pendulum mode), the N/rev lines, the operating
    points."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
    S, f, lab, pm = (np.asarray(v) for v in modal)
    colors = {"F": "tab:blue", "C": "tab:green", "T": "tab:red"}
    names = {"F": "flap (F)", "C": "chord (C)", "T": "torsion (T)"}
    for key, colour in colors.items():
        for flag in (False, True):
            sel = (lab == key) & (pm == flag)
            if np.any(sel):
                ax.plot(S[sel], f[sel], "o", ms=3.0, color=colour,
                        mfc="none" if flag else colour,
                        label=f"pendulum mode (PM), {key}" if flag else names[key])
    Wmax = max(float(S.max()), float(np.max(operating_points[0])), 1e-3)
    _campbell_frame(ax, Wmax, top, title + " (the replay's natural frequencies)", per_rev,
                    operating_points)
    return _save(fig, path, plt)


def determinant_plot(
    system, path, lo=1.0, hi=None, n=1500, title="Frequency determinant (Fig. 4)"
):
    """The paper's det T_ff(R) (poles at the pendulum frequencies, marked) and the pole-free
    function whose roots are the natural frequencies, as sign(f) log10(1 + |f|/scale)."""
    from .core.modes import natural_frequencies

    plt = _pyplot()
    hi = system.max_frequency if hi is None else hi
    w = np.linspace(lo, hi, n)
    raw = system.paper_determinant(w).real
    free = system.determinant(w)
    phase = np.exp(-1j * np.angle(free[np.argmax(np.abs(free))]))
    free = (free * phase).real

    def squash(f):
        s = np.percentile(np.abs(f), 5) + 1e-300
        return np.sign(f) * np.log10(1.0 + np.abs(f) / s)

    fig, axes = plt.subplots(2, 1, figsize=(9, 7), dpi=110, sharex=True)
    axes[0].plot(w, squash(raw), color="tab:red", lw=1.0)
    axes[0].set_ylabel("paper det T_ff (signed log)")
    axes[1].plot(w, squash(free), color="tab:blue", lw=1.0)
    axes[1].set_ylabel("pole-free det (signed log)")
    k = 0
    for a in system.absorbers:
        for wp, name in zip(a.pendulum_frequencies, ("ω_p1", "ω_p2")):
            if wp is not None and lo <= wp <= hi:
                for ax in axes:
                    ax.axvline(wp, color="tab:orange", ls="--", lw=1.0)
                y0, y1 = axes[0].get_ylim()
                axes[0].text(
                    wp,
                    y1 - (0.08 + 0.08 * k) * (y1 - y0),
                    f" {name} (pole)",
                    color="tab:orange",
                    fontsize=8,
                )
                k += 1
    roots = natural_frequencies(system, hi).real
    for ax in axes:
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.plot(roots, np.zeros_like(roots), "ko", ms=4)
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[1].set_xlabel("ω [rad/s]  (dots: natural frequencies)")
    return _save(fig, path, plt)


def campaign_plots(rows, fan, out_dir):
    """The campaign report's figures: peak root loads per bag, time near each mode per bag,
    and every bag's operating points on the Campbell diagram.  Returns {title: path}."""
    import os

    plt = _pyplot()
    keys = ("m_x", "m_z", "m_y", "v_y", "v_z")
    done = [r for r in rows if not r.get("error")]
    names = [r["name"] for r in done]
    out = {}
    x = np.arange(len(done))
    fig, axes = plt.subplots(
        5, 1, figsize=(max(6, 0.35 * len(done) + 3), 10), dpi=110, sharex=True
    )
    for ax, k in zip(axes, keys):
        v = [max((r.get("peak_root_loads") or {}).get(k, {}).get("abs", 0.0), 1e-12) for r in done]
        ax.bar(x, v, color="tab:blue")
        ax.set_yscale("log")
        ax.set_ylabel(f"peak |{ROOT_LABELS[k]}|", fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    axes[-1].set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    axes[0].set_title("Peak root loads per bag")
    # the bags' names under the bars, at 60 degrees in 7 pt: about 0.05 in a character
    below = 0.45 + 0.05 * max((len(n) for n in names), default=0)
    path = _save(fig, os.path.join(out_dir, "peak_root_loads.png"), plt, bottom=below)
    out["peak root loads per bag"] = path

    modes = sorted({m for r in done for m in (r.get("dwell_by_mode_s") or {})})
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(done) + 3), 4.5), dpi=110)
    bottom = np.zeros(len(done))
    for m in modes:
        v = np.array([(r.get("dwell_by_mode_s") or {}).get(m, 0.0) for r in done])
        ax.bar(x, v, bottom=bottom, label=m)
        bottom += v
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("time near a natural frequency [s]")
    ax.set_title("Time each bag spent within resonance_margin of a mode")
    if modes:
        ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    path = _save(fig, os.path.join(out_dir, "resonance_dwell.png"), plt, bottom=below)
    out["time near each mode"] = path

    pts = [
        np.asarray(r.get("operating_points") or np.zeros((0, 2)), dtype=float).reshape(-1, 2)
        for r in done
    ]
    allp = np.concatenate(pts) if pts else np.zeros((0, 2))
    path = os.path.join(out_dir, "campbell.png")
    fan_plot(
        fan,
        path,
        title=f"Campbell diagram with the operating points of {len(done)} bags",
        operating_points=(allp[:, 0], allp[:, 1]),
    )
    out["Campbell diagram with every bag's operating points"] = path
    return out
