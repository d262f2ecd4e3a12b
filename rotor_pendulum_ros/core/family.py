"""Modal models of one blade at every rotor speed up to a top speed, built once.

A modal analysis at a new rotor speed needs each segment's propagator exp(Omega^[6])
over the band of omega^2; ``FieldSegments`` interpolates it in s = omega^2 (ten
Chebyshev terms per segment), and building that interpolant (about 600 matrix
exponentials on the paper blade) plus the model's section properties was most of the
cost of a continued analysis.  The field is linear in Omega^2 as it is in omega^2
(A = Ac + Omega^2 A_Omega + omega^2 A_omega, ``field.section_matrices``), so each
propagator is an entire function of (Omega^2, omega^2), and so are its values at the
fixed omega^2 points of the interpolant.  The family interpolates those values in
Omega^2 over [0, top^2] once (``PiecewiseChebyshev``: Chebyshev points in Omega^2,
checked at the midpoints between them to the propagator interpolant's own 1e-12, and
the omega^2 interpolant's acceptance test applied at every Omega^2 point); a model at a
new speed then costs a small product instead of the exponentials.

Every speed uses the segmentation and factorisation schedule made for the top speed:
the local wavenumbers and the evanescent growth grow with the tension, so these are at
least as fine as the speed's own (its frequencies move by the discretisation's 1e-9,
far below the FE agreement).  A family that cannot meet its checks is not used
(``usable`` False): the caller builds the speed's own model.
"""

from __future__ import annotations

import numpy as np

from .field import PROPAGATOR_DEGREE
from .interpolant import PiecewiseChebyshev, check_error, chebyshev_matrices, to_interval
from .model import BladeSystem

#: Chebyshev points per piece in Omega^2 (the build samples 2 x this - 1 speeds)
SPEED_DEGREE = 10
#: acceptance of the Omega^2 interpolant, relative per entry (as the omega^2 one)
SPEED_TOL = 1e-12
#: the Omega^2 series' trailing terms dropped while they sum to at most this (relative, as
#: SPEED_TOL): on the paper blade's rungs 7 of the 19 terms remain, the rest round-off
#: (1e-15 each), so a model at a new speed reads about a third of the coefficients
SPEED_TRIM = 1e-13
#: largest family [bytes] (its samples while built: (2 SPEED_DEGREE - 1) x
#: (2 PROPAGATOR_DEGREE - 1) x segments x 100 doubles, 9 MB on the paper blade's 31
#: segments; its coefficients after, trimmed: 3.3 MB there); a model with more segments
#: does without (``usable`` False)
FAMILY_BYTES = 128 * 1024 * 1024


class _Unfit(Exception):
    """The omega^2 interpolant's test failed at one of the family's speeds."""


class SpeedFamily:
    """Modal models (``at``) of ``blade`` and ``absorbers`` for 0 <= Omega <= ``top_speed``
    with the band to ``max_frequency`` [rad/s]; ``cancel``: called between the build's
    speeds (raises ``errors.Cancelled`` to give up)."""

    def __init__(self, blade, absorbers, top_speed, max_frequency, cancel=None):
        self.top_speed = float(top_speed)
        self.base = base = BladeSystem(blade, absorbers, self.top_speed, max_frequency)
        seg = base.segments
        self.s_range = lo, hi = seg.s_range
        deg = PROPAGATOR_DEGREE
        nodes, mids, _, _ = chebyshev_matrices(deg)
        x = to_interval(lo, hi, np.concatenate([nodes, mids]))  # the omega^2 samples
        n = seg.count
        damped = blade.damped
        self._shape = (n * 10, 10)
        self.usable = False
        if (2 * SPEED_DEGREE - 1) * x.size * n * 100 * (16 if damped else 8) > FAMILY_BYTES:
            return

        def values(W2):
            out = np.empty((W2.size, x.size, n * 10, 10), dtype=complex if damped else float)
            for i, w2 in enumerate(W2):
                if cancel is not None:
                    cancel()
                v = seg.on_line((w2, 0.0, 0.0, 1.0)).direct(x).reshape(x.size, n * 10, 10)
                if check_error(v.reshape(x.size, -1), deg, self._shape) > 1e-12:
                    raise _Unfit
                out[i] = v
            return out

        try:
            self.speeds = PiecewiseChebyshev.build(
                values,
                0.0,
                self.top_speed**2,
                (x.size * n * 10, 10),
                degree=SPEED_DEGREE,
                tol=SPEED_TOL,
                octaves=0,
                max_depth=1,
                rows=x.size * n * 10,
                trim=SPEED_TRIM,
            )
        except _Unfit:
            return
        self.usable = self.speeds.covered

    def at(self, rotor_speed):
        """The model at ``rotor_speed`` (<= top_speed): the base model's segments on the
        speed's line, their propagator interpolant from the family."""
        W = float(rotor_speed)
        if not (self.usable and 0.0 <= W <= self.top_speed):
            raise ValueError(f"rotor speed {W} outside the family's [0, {self.top_speed}]")
        base = self.base
        V = self.speeds(np.array([W * W]))[0]  # (19 * n * 10, 10)
        n = base.segments.count
        return base.at_speed(W, samples=V.reshape(-1, n, 10, 10))
