"""Fan (Campbell) diagram: natural frequencies over rotor speed with mode tracking.

Modes at successive rotor speeds are paired by the modal assurance criterion (MAC) of
their kinetic-energy-weighted shapes on a fixed spanwise grid (w, v, phi and the
pendulum swings), with a small penalty on the frequency jump, solved as an assignment
problem; a mode without a partner starts or ends a track.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from typing import Callable, Sequence, TYPE_CHECKING

from .assignment import linear_sum_assignment
from .model import BladeSystem
from .modes import PREDICT_POINTS, band_of, mac as _mac, modal_analysis, predict_roots
from .modes import shape_signature as _signature

if TYPE_CHECKING:  # annotations only: no import at run time (no cycle)
    from .absorbers import Absorber
    from .blade import Blade

#: A pairing is accepted only above this MAC (otherwise the track ends).
MIN_MAC = 0.3


@dataclass
class FanResult:
    rotor_speeds: np.ndarray  # (n_speeds,) rad/s
    frequencies: np.ndarray  # (n_tracks, n_speeds) rad/s, NaN where absent
    labels: list  # summary: the most frequent label along each track
    pendulum_mode: list  # summary: a pendulum mode at half its speeds or more
    max_frequency: float
    point_labels: list = None  # (n_tracks, n_speeds): the label at each speed, None where absent
    point_pendulum_mode: list = (
        None  # (n_tracks, n_speeds): the flag at each speed, None where absent
    )
    damping_ratios: np.ndarray = None  # (n_tracks, n_speeds): zeta, NaN where absent

    def as_dict(self) -> dict:
        """
        Per track: the summary label and flag, and at each speed the frequency.

        The label and the flag -- the latter exactly what ``modes`` gives at that speed (one
        labelling rule, that of ``modal_analysis``; a track may change character, e.g. a flap mode
        becoming a pendulum-torsion mode as Omega rises).
        """

        def clean(v):
            return [None if not math.isfinite(x) else float(x) for x in v]

        n = len(self.labels)
        pl = self.point_labels or [[None] * self.rotor_speeds.size] * n
        pp = self.point_pendulum_mode or [[None] * self.rotor_speeds.size] * n
        zr = self.damping_ratios
        if zr is None:
            zr = np.full((n, self.rotor_speeds.size), np.nan)
        return {
            "rotor_speeds_rad_s": [float(s) for s in self.rotor_speeds],
            "modes": [
                {
                    "label": lab,
                    "pendulum_mode": bool(pm),
                    "frequencies_rad_s": clean(f),
                    "damping_ratios": clean(z),
                    "labels": list(a),
                    "pendulum_modes": list(b),
                }
                for lab, pm, f, z, a, b in zip(
                    self.labels, self.pendulum_mode, self.frequencies, zr, pl, pp
                )
            ],
        }


def fan_diagram(
    blade: Blade,
    absorbers: Sequence[Absorber],
    rotor_speeds: np.ndarray,
    max_frequency: float = 450.0,
    progress: Callable[[int, int], None] | None = None,
) -> FanResult:
    """Natural frequencies below ``max_frequency`` at each rotor speed, tracked."""
    speeds = np.asarray(rotor_speeds, dtype=float)
    grid = np.linspace(0.0, blade.span, 41)
    tracks = []  # list of dict: {index_at_speed: (freq, label, pm)}, last signature
    active = []  # track ids alive at the previous speed
    prev_sig = []
    history = []
    for i, W in enumerate(speeds):
        system = BladeSystem(blade, absorbers, W, max_frequency)
        res = modal_analysis(
            system,
            max_frequency,
            guesses=predict_roots(history[-PREDICT_POINTS:], W, band=band_of(max_frequency)),
            speed_step=(W - history[-1][0]) if history else None,
        )
        history.append((W, res.tracked_roots))
        sigs = [_signature(system, m, grid) for m in res.modes]
        assigned = [None] * len(res.modes)
        if active and res.modes:
            cost = np.zeros((len(active), len(res.modes)))
            for r, tid in enumerate(active):
                f_prev = tracks[tid]["f"][i - 1]
                for c, m in enumerate(res.modes):
                    mac = _mac(prev_sig[r], sigs[c])
                    cost[r, c] = -(mac - 0.5 * abs(m.frequency - f_prev) / max(max_frequency, 1.0))
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols):
                if _mac(prev_sig[r], sigs[c]) >= MIN_MAC:
                    assigned[c] = active[r]
        new_active, new_sig = [], []
        for c, m in enumerate(res.modes):
            tid = assigned[c]
            if tid is None:
                tid = len(tracks)
                tracks.append(
                    {
                        "f": np.full(speeds.size, np.nan),
                        "z": np.full(speeds.size, np.nan),
                        "labels": [],
                        "pm": [],
                        "at": [None] * speeds.size,
                        "pm_at": [None] * speeds.size,
                    }
                )
            tracks[tid]["f"][i] = m.frequency
            tracks[tid]["z"][i] = m.damping_ratio
            tracks[tid]["at"][i] = m.label
            tracks[tid]["pm_at"][i] = bool(m.pendulum_mode)
            tracks[tid]["labels"].append(m.label)
            tracks[tid]["pm"].append(m.pendulum_mode)
            new_active.append(tid)
            new_sig.append(sigs[c])
        active, prev_sig = new_active, new_sig
        if progress is not None:
            progress(i + 1, speeds.size)
    freqs = np.array([t["f"] for t in tracks]) if tracks else np.zeros((0, speeds.size))
    labels = [max(set(t["labels"]), key=t["labels"].count) for t in tracks]
    order = np.argsort([np.nanmin(f) if np.any(np.isfinite(f)) else np.inf for f in freqs])
    return FanResult(
        rotor_speeds=speeds,
        frequencies=freqs[order] if len(order) else freqs,
        labels=[labels[k] for k in order],
        pendulum_mode=[2 * sum(tracks[k]["pm"]) >= len(tracks[k]["pm"]) for k in order],
        max_frequency=float(max_frequency),
        point_labels=[tracks[k]["at"] for k in order],
        point_pendulum_mode=[tracks[k]["pm_at"] for k in order],
        damping_ratios=(
            np.array([tracks[k]["z"] for k in order]) if len(order) else freqs.copy()
        ),
    )
