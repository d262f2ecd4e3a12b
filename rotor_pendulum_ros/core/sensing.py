"""Virtual sensing for the node (no ROS here): instantaneous root-load samples and the
rotor azimuth in, the identified harmonic load and its consequences out.

Samples are demodulated over a sliding window of whole revolutions
(:class:`~rotor_pendulum_ros.core.demodulate.SlidingDemodulator`, fitting every order
from 1 to the principal order + 2 so that the others do not leak into it); once a
revolution, when the window is full, the principal order's phasors of the five root
loads, with their standard deviations, go through ``core.identify.identify`` at the
current rotor speed.  The azimuth of a sample is the rotor joint's position of the
newest rotor-speed message advanced at its speed to the sample's stamp, unwrapped.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from .demodulate import SlidingDemodulator
from .errors import RotorPendulumError
from .identify import identify
from .response import ROOT_LOADS


#: relative accuracy the identification credits the model with (of the largest root load):
#: its rotor-speed interpolant (SWEEP_TOL 1e-10 per entry) and the march give the unit
#: responses to a few 1e-9 of the loads (measured: 6e-9 on the paper's blade), so 1e-6
#: leaves a margin and is far below any measurement's noise
MODEL_ACCURACY = 1e-6


@dataclass
class SensingResult:
    rotor_speed: float
    frequency: float
    identification: object  # core.identify.Identification
    hub: list  # [core.hub.HubHarmonic]
    stamp_ns: int


class VirtualSensor:
    """Identify the principal order's load at the estimator's load station from measured
    root-load samples; H comes from the estimator's rotor-speed interpolant
    (``Estimator.unit_response``: a fraction of a millisecond, the node's model)."""

    def __init__(self, estimator, revolutions=4.0):
        self.estimator = estimator
        self.station = float(estimator.settings.harmonic_load_station)
        self.k = int(estimator.config.harmonic)
        self.demod = SlidingDemodulator(
            tuple(range(1, self.k + 3)), channels=5, revolutions=revolutions
        )
        self._speed = None  # (Omega, psi unwrapped at stamp, stamp_s)
        self._next = None  # azimuth of the next identification
        self._t0 = None  # stamps are taken relative to the first (float seconds since the
        # epoch would keep only 0.2 us: a phase error of 1e-5 rad at 4/rev)

    def _seconds(self, stamp_ns):
        if self._t0 is None:
            self._t0 = int(stamp_ns)
        return (int(stamp_ns) - self._t0) * 1e-9

    def on_rotor_speed(self, W, position, stamp_ns):
        """The rotor speed [rad/s] and the rotor joint's position [rad] (None: none in
        the message; the azimuth is then integrated from the speed)."""
        t = self._seconds(stamp_ns)
        if self._speed is None:
            psi = 0.0 if position is None else float(position)
        else:
            W0, psi0, t0 = self._speed
            pred = psi0 + W0 * (t - t0)
            if position is None or not math.isfinite(position):
                psi = pred
            else:  # the position unwrapped to the turn nearest the prediction
                turns = round((pred - float(position)) / (2.0 * math.pi))
                psi = float(position) + 2.0 * math.pi * turns
        self._speed = (float(W), psi, t)

    def azimuth(self, stamp_ns):
        W, psi, t = self._speed
        return psi + W * (self._seconds(stamp_ns) - t)

    def on_measurement(self, stamp_ns, root):
        """One sample of the five root loads {name: value} (the instantaneous signals);
        True when an identification is due (a full window, one revolution since the last)."""
        if self._speed is None:
            raise RotorPendulumError("measured_root_loads: arrived before any rotor speed")
        psi = self.azimuth(stamp_ns)
        self.demod.add(self._seconds(stamp_ns), psi, [float(root[k]) for k in ROOT_LOADS])
        if not self.demod.full:
            self._next = None
            return False
        if self._next is None or psi >= self._next:
            self._next = psi + 2.0 * math.pi
            return self._speed[0] > 0.0
        return False

    def snapshot(self, stamp_ns):
        """(Omega, measured phasors, sigma, stamp) of the current window: quick, so that a
        caller can take it under its lock and :meth:`solve` outside."""
        ph = self.demod.phasors()
        if ph is None:
            raise RotorPendulumError("measured_root_loads: the window cannot be demodulated")
        j = ph.orders.index(self.k)
        measured = {k: complex(v) for k, v in zip(ROOT_LOADS, ph.value[j])}
        floor = self.sigma_floor(measured)
        sigma = {
            k: float(math.hypot(ph.std[j][i].max(), floor[k])) for i, k in enumerate(ROOT_LOADS)
        }
        return self._speed[0], measured, sigma, int(stamp_ns)

    def sigma_floor(self, measured):
        """{root load: the smallest standard deviation its phasor is given}: MODEL_ACCURACY of
        the largest measured root load, moments taken over the span (N m / m against N).

        The demodulation's own deviation is the scatter of the samples about the fitted
        harmonics; with exact samples it is round-off (1e-12 and less), and the chi-square
        test would then weigh the model's own approximation (its rotor-speed interpolant
        agrees with the direct model to a few 1e-9 of the loads) as a mismatch, so that
        noise-free samples consistent with the model would fail it.  Measurement noise
        above the floor is unaffected."""
        span = self.estimator.config.blade.span
        unit = {k: (span if k.startswith("m_") else 1.0) for k in ROOT_LOADS}
        scale = max((abs(v) / unit[k] for k, v in measured.items()), default=0.0)
        return {k: max(MODEL_ACCURACY * scale * unit[k], 1e-12) for k in ROOT_LOADS}

    def identify(self, stamp_ns, unknowns=("q", "l_y", "l_z")):
        """The :class:`SensingResult` of the current window."""
        return self.solve(self.snapshot(stamp_ns), unknowns)

    def solve(self, snap, unknowns=("q", "l_y", "l_z")):
        """The :class:`SensingResult` of a :meth:`snapshot`."""
        W, measured, sigma, stamp_ns = snap
        om = self.k * W
        est = self.estimator
        unit = est.unit_response(W)
        res = identify(
            est.system(W), om, measured, sigma, unknowns, station=self.station, unit=unit
        )
        hub = est.hub(W, {self.k: res.predicted["root_loads"]})
        return SensingResult(W, om, res, hub, int(stamp_ns))


def measured_root_loads(force, torque):
    """The five root loads of a measured wrench (the root_loads topic's mapping)."""
    vals = tuple(force) + tuple(torque)
    if len(vals) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
        raise RotorPendulumError("measured_root_loads: all wrench components must be finite")
    return {
        "m_x": torque[0],
        "m_y": torque[1],
        "m_z": torque[2],
        "v_y": force[1],
        "v_z": force[2],
    }
