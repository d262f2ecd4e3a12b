"""Natural frequencies, mode shapes and mode labels of the clamped-free blade.

Frequencies are the roots of the pole-free frequency determinant (``model``; the
paper's eq. 21/22 times a1 a2 per spherical pendulum, a2 per simple one).  For each root
the null vector of the augmented system gives z_f(0) and the pendulum angles (eq. 9),
and the state is carried along the span for the mode shape.

Normalisation (documented for the pendulum angles of Table 1 style outputs): each mode
is scaled to unit generalised mass,
``int (m |w|^2 + m |v|^2 + I_p |phi|^2) dx + sum M |dp|^2 = 1 kg m^2``, with the phase
chosen so that the largest blade displacement is real and positive.  Ratios such as
theta1/theta2 do not depend on this choice.

Labels follow the paper's footnotes: F (predominantly flapwise bending, largest share of
kinetic energy in w), C (chordwise bending, v), T (torsion, phi).  A mode is flagged as a
pendulum mode (the paper's PM) when it is assigned to one of the free pendulum angles
whose uncoupled frequency lies in the band (one mode per angle, each mode at most once,
maximising the total score), the score being how much the rod's swing |l theta|^2 weighs
against the blade's mean-square displacement (a measure that does not depend on the absorber
mass, so it holds as M -> 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .assignment import linear_sum_assignment
from .errors import SolverError
from .model import BladeSystem
from .roots import (
    INNER_VERTICAL_PIECES,
    accept_roots,
    contour_points,
    count_roots,
    deflate,
    search_band,
    secant,
    vertical_samples,
)

#: Cells per rad/s of band for the counted root search (at least MIN_GRID): 4 rad/s
#: cells, half as tall; the count does not depend on it, only how often an edge needs
#: subdividing and how many roots share a cell.
GRID_PER_RAD_S = 0.25
MIN_GRID = 96
#: Widest cell [rad/s] of the contours that count the roots at the band's ends in the
#: continuation (``continue_roots``): the counted search's (1 / GRID_PER_RAD_S).
EDGE_CELL = 1.0 / GRID_PER_RAD_S


@dataclass
class Mode:
    """
    One natural mode.

    frequency: natural frequency [rad/s] (real part of the complex root);
    frequency_imag: imaginary part of the root [rad/s] (zero without hinge offsets or
        damping; ``damping_ratio`` = Im / |root|);
    label: 'F', 'C' or 'T'; pendulum_mode: True for the paper's PM modes;
    energy_shares: kinetic-energy shares {'flap', 'chord', 'torsion', 'absorbers'};
    pendulum_angles: {absorber: {'theta1': complex, 'theta2': complex}} [rad];
    x: stations [m]; shape: complex state (n_x, 10) along the span.
    """

    frequency: float
    frequency_imag: float
    label: str
    pendulum_mode: bool
    energy_shares: dict
    pendulum_angles: dict
    x: np.ndarray = field(repr=False)
    shape: np.ndarray = field(repr=False)

    @property
    def damping_ratio(self) -> float:
        """
        Return the damping ratio zeta = Im omega / |omega| (motion e^{i omega t}).

        Positive when the mode decays (structural damping, hinge dampers), about 1e-5 from hinge
        offsets alone.
        """
        mag = math.hypot(self.frequency, self.frequency_imag)
        return self.frequency_imag / mag if mag > 0.0 else 0.0


@dataclass
class ModalResult:
    """
    The natural modes in the band at one rotor speed.

    ``roots``: the modes' complex roots; ``entering``: the free pendulum angles' roots
    left of the band (at rest at 0, where the band's function divides them out), which
    enter it as the rotor speeds up -- a continuation's history carries them
    (:attr:`tracked_roots`) so that their first speeds in the band are predicted too.
    """

    rotor_speed: float
    max_frequency: float
    modes: list
    pendulum_frequencies: dict
    roots: np.ndarray | None = field(default=None, repr=False)
    entering: np.ndarray = field(default_factory=lambda: np.zeros(0, complex), repr=False)

    @property
    def frequencies(self) -> np.ndarray:
        return np.array([m.frequency for m in self.modes])

    @property
    def labels(self) -> list:
        return [m.label for m in self.modes]

    @property
    def tracked_roots(self) -> np.ndarray:
        """Return what a continuation's history keeps: the entering roots, then the band's."""
        band = np.zeros(0, complex) if self.roots is None else self.roots
        return np.concatenate([self.entering, band])


def nearest_modes(modal, w, margin):
    """The resonance rule (node, replay and CLI): for each excitation ``w`` [rad/s] (array)
    the index of the natural frequency of ``modal`` nearest to it, the relative distance
    |w - f| / f, and whether that is within ``margin``.  Needs at least one mode."""
    f = modal.frequencies
    d = np.abs(np.asarray(w, dtype=float)[..., None] - f)
    k = np.argmin(d, axis=-1)
    rel = np.take_along_axis(d, k[..., None], axis=-1)[..., 0] / f[k]
    return k, rel, rel <= margin


def band_of(max_frequency):
    """(lo, top) [rad/s]: the band searched below ``max_frequency`` (from a thousandth of
    it: the roots a pendulum has at 0 at rest are divided out, ``band_function``)."""
    top = float(max_frequency)
    return max(1e-3 * top, 1e-2), top


def _band(system, max_frequency, min_frequency=None):
    lo, top = band_of(system.max_frequency if max_frequency is None else max_frequency)
    return (lo if min_frequency is None else min_frequency), top


def natural_frequencies(
    system: BladeSystem, max_frequency=None, min_frequency=None, guesses=None, speed_step=None,
    recorder=None,
):
    """Complex roots of the frequency determinant with real part in the band.

    With ``guesses`` (the roots of a nearby rotor speed, for fans and replays) the roots
    are continued from them and the full scan runs only if the continuation cannot be
    trusted (see :func:`continue_roots`).  ``speed_step``: how far [rad/s] the rotor speed
    of the guesses is from this one; it sets how far from the band's ends an entering
    root is looked for (``entry_margin``).  ``recorder``: a :class:`RecordedMarch` the
    continuation's first secant evaluation is made by (its states serve the shapes).
    """
    lo, top = _band(system, max_frequency, min_frequency)
    height = system.damping_height(top)
    check_modal_work(
        system.segments.count, lo, top, system.n_unknowns, system.rotor_speed, height
    )
    # a pass searched again (finer, or a tall contour's inner edges in full) is held to
    # the budget too; what the budget lets through is the first pass (check_modal_work)
    max_samples = budget_samples(system.segments.count, system.n_unknowns)
    seeds = [z for a in system.absorbers for z in a.uncoupled_roots()]
    fun = band_function(system, lo, seeds)
    if recorder is not None:
        recorder.divisor = band_divisor(system, lo, seeds)
    cluster = root_cluster(system)
    roots = None
    if guesses is not None and len(guesses):
        roots = continue_roots(
            fun,
            np.asarray(guesses),
            lo,
            top,
            margin=entry_margin(speed_step, lo, top),
            min_delta=height,
            cluster=cluster,
            seeds=seeds,
            max_samples=max_samples,
            recorder=recorder,
        )
    if roots is None:
        roots = counted_roots(
            fun, lo, top, min_delta=height, cluster=cluster, seeds=seeds,
            max_samples=max_samples,
        ).roots
    return roots


def root_cluster(system):
    """How many roots may lie together in one cell of the search (``roots.line_pieces``):
    one per free pendulum angle (pendulums tuned alike put theirs side by side) and two
    blade modes."""
    return system.n_unknowns - 5 + 2


def entering_roots(system, lo):
    """Each free pendulum angle's uncoupled root of positive frequency
    (``AbsorberAtStation.uncoupled_roots``, the first of its pair) left of ``lo``: the
    roots that enter the band from below as the rotor speeds up (at rest all at 0)."""
    r = [z for a in system.absorbers for z in a.uncoupled_roots()[0::2]]
    return np.array(sorted((z for z in r if z.real < lo), key=lambda z: z.real), complex)


def band_function(system, lo, uncoupled=None):
    """The frequency function of the band [lo, ...]: ``system.determinant`` divided by
    (omega - r) for each uncoupled pendulum root r left of the band and near its start
    (real part below lo, |r| < 2 lo; ``AbsorberAtStation.uncoupled_roots``).  Those roots
    lie outside every contour of the band, so the counts and the roots in the band are the
    function's own, but their coupled partners no longer turn the phase along the
    contour's left edge (roots further away turn it too little to matter): at rest the
    free pendulums put a zero of order two per angle (one if damped) at omega = 0, and
    slowly turning they stay near it, lo (0.45 rad/s) from the first cell, where several
    of them turned the phase by more than a full turn between samples (three spherical
    pendulums at rest: 11 roots counted for 9).  At rest the division is exact: the
    quotient is entire.  Each factor is taken relative to sqrt(lo omega_top), so that its
    size stays near one over the band and a product of hundreds of them cannot overflow.
    ``uncoupled``: the absorbers' uncoupled roots, if the caller has them."""
    divisor = band_divisor(system, lo, uncoupled)
    if divisor is None:
        return system.determinant

    def fun(omega):
        z = np.asarray(omega, dtype=complex)
        return system.determinant(z) / divisor(z)

    return fun


def band_divisor(system, lo, uncoupled=None):
    """What :func:`band_function` divides the determinant by, a function of omega; None
    where it divides by nothing."""
    if uncoupled is None:
        uncoupled = [z for a in system.absorbers for z in a.uncoupled_roots()]
    r = np.array([z for z in uncoupled if z.real < lo and abs(z) < 2 * lo], dtype=complex)
    if r.size == 0:
        return None
    c = math.sqrt(lo * max(system.max_frequency, lo))

    def divisor(z):
        return np.prod((np.asarray(z, dtype=complex)[..., None] - r) / c, axis=-1)

    return divisor


class RecordedMarch:
    """The band function by the march that also records the states (``record=True``), at
    most once: the secant's first iterates of a continuation, whose last step lands within
    1e-8 of them, are where the mode shapes are wanted too (:func:`mode_shapes` takes them
    from here; its determinant is ``system.determinant``'s to 1e-12)."""

    def __init__(self, system, divisor=None):
        self.system, self.divisor = system, divisor
        self.points = self.march = None

    def __call__(self, z):
        """The band function at ``z`` (recorded), or None once recorded or beyond one
        march's chunk."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        if self.points is not None or z.size > self.system.march_chunk(record=True):
            return None
        m = self.system.march(z, record=True)
        self.points, self.march = z.copy(), m
        v = np.linalg.det(m.M)
        return v if self.divisor is None else v / self.divisor(z)


#: Largest work of a natural-frequency computation: segments times the samples of the
#: counted search's first pass (its lines, and the vertical edges of a contour made tall
#: by damping: :func:`pass_samples`), for a model of BUDGET_UNKNOWNS unknowns (on a 2-core
#: machine about 5 s undamped -- the paper blade to 2000 rad/s, 94,500, in 0.5 s -- and up
#: to 40 s for a contour half the band tall, whose roots take longer to refine).  Every
#: caller is held to it -- the command line, replay, the fan and the node alike -- before
#: the search begins, and each pass searched again is held to it too (counted_roots).
MODAL_WORK_BUDGET = 1_000_000
#: the unknowns of the case the budget is measured on (the paper's Table 2: the root's five
#: and one spherical pendulum's two angles).  A sample of a segment costs more with more:
#: the solution stack has k columns and 10 + 2 p rows (measured per segment and sample:
#: 2.8 us at 13 unknowns, 17 at 37, 54 at 69; about k^2), so the work counts (k / 7)^2.
BUDGET_UNKNOWNS = 7


def modal_work(segments, lo, top, unknowns=BUDGET_UNKNOWNS, delta=0.0):
    """The work of a counted search over [lo, top] (``lo`` None: the band's default) of a
    model of ``segments`` segments and ``unknowns`` unknowns, in segment evaluations of a
    model of BUDGET_UNKNOWNS; ``delta``: the contour's half height
    (``BladeSystem.damping_height``), whose vertical edges a damped search samples too."""
    return segments * search_samples(top, lo, delta) * _unknowns_cost(unknowns)


def budget_samples(segments, unknowns=BUDGET_UNKNOWNS):
    """Samples of one pass of the counted search the work budget allows a model of
    ``segments`` segments and ``unknowns`` unknowns."""
    return MODAL_WORK_BUDGET / (segments * _unknowns_cost(unknowns))


def _unknowns_cost(unknowns):
    """A segment sample's cost with ``unknowns`` unknowns, in BUDGET_UNKNOWNS's (k / 7)^2."""
    return max(1.0, (unknowns / BUDGET_UNKNOWNS) ** 2)


def check_modal_work(segments, lo, top, unknowns=BUDGET_UNKNOWNS, rotor_speed=None,
                     delta=0.0):
    """Refuse a counted search that exceeds MODAL_WORK_BUDGET, before any of it is done.

    A BudgetError on ``max_frequency``, or on ``absorbers.names`` when the search of a
    model with BUDGET_UNKNOWNS would be within the budget (the pendulums' angles make it
    too much).  ``delta``: the contour's half height (a damped model's, see
    :func:`modal_work`).
    """
    from .model import BudgetError

    work = modal_work(segments, lo, top, unknowns, delta)
    if work <= MODAL_WORK_BUDGET:
        return
    at = f" at Omega = {rotor_speed:g} rad/s" if rotor_speed is not None else ""
    tall = f", a contour {delta:g} rad/s tall for its damping" if delta > 0.0 else ""
    detail = (
        f"natural frequencies to {top:g} rad/s{at} would take {work:.3g} segment evaluations "
        f"({segments} segments, {unknowns} unknowns{tall}); the work budget is "
        f"{MODAL_WORK_BUDGET:.3g}"
    )
    if modal_work(segments, lo, top, delta=delta) <= MODAL_WORK_BUDGET:
        n_angles = unknowns - 5
        raise BudgetError("absorbers.names", f"{n_angles} pendulum angles", detail)
    raise BudgetError("max_frequency", top, detail)


def _grid(lo, top, min_grid=MIN_GRID):
    """Grid points of the counted search's first pass over [lo, top]."""
    return max(min_grid, int(math.ceil(GRID_PER_RAD_S * (top - lo))))


def pass_samples(lo, top, n_grid, delta, inner=INNER_VERTICAL_PIECES):
    """Samples of one pass of the counted search on ``n_grid`` points with half height at
    least ``delta`` (its three lines, and the vertical edges of a tall contour: the inner
    ones in ``inner`` pieces a half, None: in full; before any subdivision or
    refinement)."""
    width = (top - lo) / (n_grid - 1)
    return 3 * n_grid + vertical_samples(n_grid, width, max(0.5 * width, delta), inner)


def search_samples(top, lo=None, delta=0.0):
    """Samples of the counted search's first pass over a band to ``top`` (see
    :func:`pass_samples`): what the work budget counts."""
    lo = max(1e-3 * top, 1e-2) if lo is None else lo
    return pass_samples(lo, top, _grid(lo, top), delta)


def counted_roots(fun, lo, top, min_grid=MIN_GRID, min_delta=0.0, cluster=None, seeds=None,
                  max_samples=math.inf):
    """The band's roots by the counted search (``roots.search_band``); a count the roots
    found do not match is searched again on a grid twice as fine, then a SolverError.
    ``min_delta``: the contour's half height at least this (damped roots lie that far
    from the real axis: ``BladeSystem.damping_height``); ``cluster``: see
    :func:`root_cluster`; ``seeds``: starting points tried first (``search_band``);
    ``max_samples``: a pass that would take more (:func:`pass_samples`; a tall contour's
    inner edges in full grow with the square of the grid) is not made: the SolverError
    says so."""
    n_grid = _grid(lo, top, min_grid)
    res = None
    for attempt in range(3):
        # the contour's half height: half a cell (no lower near 0: the roots a pendulum
        # has there at rest are divided out, band_function)
        delta = max(0.5 * (top - lo) / (n_grid - 1), min_delta)
        # a tall (damped) contour is searched with its inner vertical edges sampled
        # coarsely first (INNER_VERTICAL_PIECES: most of its work otherwise); when every
        # counted root was found but cells disagree (a turn an inner edge hid), in full
        tall = delta > 0.5 * (top - lo) / (n_grid - 1)
        for inner in (INNER_VERTICAL_PIECES, None) if tall else (None,):
            samples = pass_samples(lo, top, n_grid, delta, inner)
            if samples > max_samples:
                raise SolverError(
                    f"natural frequencies in [{lo:g}, {top:g}] rad/s: "
                    + (
                        f"the argument principle counts {res.counted} but {res.roots.size} "
                        "were found, and searching again "
                        if res is not None
                        else "the search "
                    )
                    + f"would take {samples} samples, beyond the work budget's "
                    f"{max_samples:.0f}"
                )
            res = search_band(
                fun, lo, top, n_grid=n_grid, delta=delta, cluster=cluster, seeds=seeds,
                inner=inner,
            )
            if res.complete:
                return res
            if res.roots.size != res.counted:
                break  # roots missing, not misplaced: a finer grid
        n_grid = 2 * n_grid + 1
    raise SolverError(
        f"natural frequencies in [{lo:g}, {top:g}] rad/s: the argument principle counts "
        f"{res.counted} but {res.roots.size} were found"
    )


#: cells of a window searched again by the counted search when the continuation cannot
#: vouch for the roots in it (at least this many, GRID_PER_RAD_S otherwise)
WINDOW_GRID = 24


def _recount(fun, roots, windows, lo, top, min_delta=0.0, cluster=None, seeds=None,
             max_samples=math.inf, found=(), starts=()):
    """``roots`` with those inside each window (a, b) replaced by the window's roots;
    None if the windows cover most of the band (the full scan is as cheap).

    A window's roots are the distinct converged roots of ``found`` inside its contour
    (the continuation's secant, trusted or not) when the argument principle counts that
    many zeros inside it -- as many distinct zeros as the contour holds is all of them,
    the counted search's own proof, without its search from scratch (at a veering 15-20
    marches, against the count's one) -- else the window's counted search."""
    merged = []
    for a, b in sorted((max(lo, a), min(top, b)) for a, b in windows):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    if sum(b - a for a, b in merged) > 0.5 * (top - lo):
        return None
    keep = [r for r in roots if not any(a <= r.real <= b for a, b in merged)]
    for a, b in merged:
        n_grid = _grid(a, b, WINDOW_GRID)  # the contour of the counted search's first pass
        delta = max(0.5 * (b - a) / (n_grid - 1), min_delta)
        inside = accept_roots(found, a, b, delta, [])
        groups = (seeds or (), starts)
        if inside or accept_roots([z for g in groups for z in g], a, b, delta, inside):
            n, reliable = count_roots(fun, a, b, n_grid, delta, cluster=cluster)
            if reliable and n > len(inside):
                inside += _deflated_roots(fun, inside, groups, a, b, delta, n - len(inside))
            if reliable and n == len(inside):
                keep.extend(inside)
                continue
        try:
            keep.extend(
                counted_roots(
                    fun, a, b, min_grid=WINDOW_GRID, min_delta=min_delta, cluster=cluster,
                    seeds=seeds, max_samples=max_samples,
                ).roots
            )
        except SolverError:
            return None  # the whole band's search decides

    return np.array(sorted(keep, key=lambda z: z.real), dtype=complex)


#: Secant steps a start of :func:`_deflated_roots` is given (a start that needs more is a
#: poor one: the counted search decides).
DEFLATED_STEPS = 12


def _deflated_roots(fun, known, groups, a, b, delta, wanted, tol=1e-8):
    """Up to ``wanted`` roots of ``fun`` inside the window [a, b] x [-delta, delta] other
    than ``known``: the secant from each start of each group of ``groups`` in turn on
    ``fun`` divided by (omega - r) for each root r known or found so far (the same roots
    but those, so that no start converges to one again), until ``wanted`` are found.
    Where the pendulum roots enter the band or cross a blade mode (the run-up's first
    speeds) the absorbers' uncoupled roots, then the guesses, are such starts."""
    known = [complex(z) for z in known]
    out = []
    for starts in groups:
        if len(out) >= wanted:
            break
        z0 = np.asarray(accept_roots(starts, a, b, delta, known + out), dtype=complex)
        if z0.size == 0:
            continue
        deflated = deflate(fun, known + out, max(b - a, 1.0))
        x, ok = secant(deflated, z0, z0 * (1 + 1e-6) + 1e-6, tol, maxiter=DEFLATED_STEPS)
        out += accept_roots(x[ok], a, b, delta, known + out)[: wanted - len(out)]
    return out


#: History entries a prediction extrapolates through (at most): the roots are smooth in
#: Omega between veerings, and along a run-up in 0.6 rad/s steps the paper blade's are
#: predicted to 4e-7 by five (2e-5 by three), within a secant step of converging.
PREDICT_POINTS = 5
#: A root's higher-order prediction is taken where it lies this close (relative) to the
#: quadratic's through the newest three entries, the quadratic's elsewhere.
PREDICT_AGREEMENT = 1e-4
#: A prediction's largest sum of |Lagrange weights| (its error amplification): an older
#: entry that would take it beyond (a step far past the history's spacing) is left out.
PREDICT_AMPLIFICATION = 64.0


def predict_roots(history, rotor_speed, band=None):
    """Roots at ``rotor_speed`` predicted from ``history`` [(Omega, roots), ...] (newest
    last): Lagrange extrapolation in Omega through the newest entries (up to
    PREDICT_POINTS: quartic) in which every newest root has a partner (``_partners``: an
    entry with roots more, which have left the band (lo, top) = ``band`` since, still
    serves), as long as the weights' amplification stays within PREDICT_AMPLIFICATION,
    root by root where it agrees with the quadratic's through the newest three
    (PREDICT_AGREEMENT); with one entry, its roots."""
    if not history:
        return None
    W1, r1 = history[-1]
    if r1 is None:
        return None
    r1 = np.asarray(r1)
    pts = [(W1, r1)]
    for W, r in reversed(history[:-1]):
        if len(pts) == PREDICT_POINTS or r is None or any(W == p[0] for p in pts):
            break
        matched = _partners(r1, np.asarray(r), band, MAX_ROOT_SLOPE * abs(W1 - W))
        if matched is None or _amplification([p[0] for p in pts] + [W], rotor_speed) > \
                PREDICT_AMPLIFICATION:
            break
        pts.append((W, matched))
    high = _extrapolate(pts, rotor_speed)
    if len(pts) <= 3:
        return high
    low = _extrapolate(pts[:3], rotor_speed)
    # a root the higher order moves from the quadratic's by more than PREDICT_AGREEMENT is
    # not smooth over the history (crowded, veering roots): the quadratic's
    return np.where(np.abs(high - low) <= PREDICT_AGREEMENT * np.abs(low), high, low)


def _extrapolate(pts, x):
    out = np.zeros(len(pts[0][1]), dtype=complex)
    for i, (_, ri) in enumerate(pts):
        out = out + _lagrange_weight(pts, i, x) * ri
    return out


def _lagrange_weight(pts, i, x):
    w = 1.0
    for j, (Wj, _) in enumerate(pts):
        if j != i:
            w *= (x - Wj) / (pts[i][0] - Wj)
    return w


def _amplification(speeds, x):
    """sum |w_i| of the Lagrange weights through ``speeds`` at ``x``."""
    pts = [(W, None) for W in speeds]
    return sum(abs(_lagrange_weight(pts, i, x)) for i in range(len(pts)))


def _partners(r1, r, band=None, reach=None):
    """``r``'s partner of each root of ``r1``, in r1's order: r itself when it has as
    many (the roots keep their order between crossings, however close they crowd); r
    without the roots it has more at one end of the band (lo, top) = ``band`` when only
    there could they have left it (within ``reach`` of it in r, and no root of r within
    ``reach`` of the other end: a root leaves the band only at its ends); else each one's
    nearest in r, one each, closer than half the gap from that root to its neighbours in
    r1 (clustered roots moving further than that, as ten pendulums' do, have none); None
    if one has none."""
    if r.size == r1.size:
        return r
    if r.size < r1.size or r1.size == 0:
        return None
    d = r.size - r1.size
    if band is not None and reach is not None:
        lo, top = band
        rs = r[np.argsort(r.real)]
        at_top = bool(np.all(rs.real[-d:] >= top - reach)) and rs.real[0] > lo + reach
        at_bottom = bool(np.all(rs.real[:d] <= lo + reach)) and rs.real[-1] < top - reach
        if at_top != at_bottom and np.array_equal(np.argsort(r1.real), np.arange(r1.size)):
            return rs[:-d] if at_top else rs[d:]
    k = np.argmin(np.abs(r1[:, None] - r[None, :]), axis=1)
    if np.unique(k).size != k.size:
        return None
    order = np.argsort(r1.real)
    gaps = np.diff(r1.real[order])
    room = np.minimum(np.concatenate([[np.inf], gaps]), np.concatenate([gaps, [np.inf]]))
    half = np.empty(r1.size)
    half[order] = 0.5 * room
    if np.any(np.abs(r[k] - r1) >= half):
        return None
    return r[k]


#: Upper bound of |d omega_n / d Omega| for the margin of entering roots: flap modes have
#: omega_n^2 = omega_n0^2 + K_n Omega^2, so the slope is below sqrt(K_n) (2.7 for the
#: second flap mode, about 4 for the third); pendulum modes scale with Omega (omega_p1 /
#: Omega = 3.3 on the paper's design).  8 leaves a factor of two.
MAX_ROOT_SLOPE = 8.0


def entry_margin(speed_step, lo, top):
    """How far inside the band a root can have entered after a rotor-speed step:
    MAX_ROOT_SLOPE |step|, at least 10 rad/s; unknown step: a fifth of the band."""
    if speed_step is None or not math.isfinite(speed_step):
        return max(10.0, 0.2 * (top - lo))
    return min(max(10.0, MAX_ROOT_SLOPE * abs(speed_step)), top - lo)


def continue_roots(
    fun, guesses, lo, top, tol=1e-8, margin=None, min_delta=0.0, cluster=None, seeds=None,
    max_samples=math.inf, recorder=None,
):
    """Refine predicted roots; None when the prediction is not safe to use.

    A refined root is trusted when its guess converged to it, it lies closer to the guess
    than a quarter of the distance to the neighbouring guesses and no other guess reached
    it.  Where roots are not trusted (a veering pair, roots crowding at the start of a
    run-up) the stretch between their trusted neighbours (midway to them) is searched
    again by the counted search, and so is an end of the band within ``margin`` where a
    root may have entered (a root can only enter the band at its ends: inside, roots move
    continuously with the rotor speed).  None (the caller scans the whole band) when
    those windows would cover half the band or more.  Entering roots are looked for
    within ``margin`` of the ends (default: a fifth of the band, at least 10 rad/s): a
    step of the continuation moves a root by much less.  ``recorder``: see
    :func:`natural_frequencies`.
    """
    g = np.sort_complex(np.asarray(guesses, dtype=complex))
    g = g[(g.real > lo) & (g.real < top)]
    if g.size == 0:
        return None
    # the band's ends: the argument principle counts the roots within ``m`` of each end
    # (all of them, known or not: an entering root can overtake the lowest known one, as
    # the pendulum modes do, rising from 0 like Omega, at the start of a run-up).  The
    # contours are placed from the guesses (an inner edge midway between the guess
    # nearest to it and the next, clear of both roots) and sampled in the same call as
    # the secant's two starting points
    m = max(10.0, 0.2 * (top - lo)) if margin is None else margin
    height = 0.5 * (top - lo) / (_grid(lo, top) - 1)  # the counted search's half height
    ends = []
    for a, b, inner in ((lo, min(top, lo + m), 1), (max(lo, top - m), top, 0)):
        if b <= a:
            continue
        edge = b if inner else a
        near = g[np.abs(g.real - edge) < 0.05 * m]
        if near.size:
            others = np.sort(g.real)
            k = int(np.searchsorted(others, near[0].real))
            nb = others[k + 1] if inner and k + 1 < others.size else (others[k - 1] if k else lo)
            edge = 0.5 * (near[0].real + nb)
            a, b = (a, max(edge, a + 0.5 * m)) if inner else (min(edge, b - 0.5 * m), b)
        # half height at least the counted search's own (a root it counts is counted here
        # too), in a narrow band (whose search has small cells) half of an eighth of the
        # window; cells twice as wide as the contour is tall, at most the counted search's
        narrow = min(0.5 * (b - a) / max(8, int(math.ceil(0.5 * (b - a)))), 2.0 * lo)
        delta = max(narrow, height, min_delta)
        cells = max(2, int(math.ceil((b - a) / min(2.0 * delta, EDGE_CELL))))
        ends.append((a, b, cells + 1, delta))
    g1 = g * (1 + 1e-6) + 1e-6
    pts = [contour_points(*e, cluster=cluster) for e in ends]
    F = fun(np.concatenate([g, g1] + pts))

    def first_recorded(z):  # the secant's first evaluation by ``recorder``, if given
        v = recorder(z) if recorder is not None else None
        return fun(z) if v is None else v

    x, ok = secant(first_recorded, g, g1, tol, maxiter=40, f0=F[: g.size],
                   f1=F[g.size: 2 * g.size])
    at_ends, pos = [], 2 * g.size
    for e, z in zip(ends, pts):
        at_ends.append((e, F[pos: pos + z.size]))
        pos += z.size
    gaps = np.diff(g.real)
    room = np.minimum(np.concatenate([[np.inf], gaps]), np.concatenate([gaps, [np.inf]]))
    good = ok & (np.abs(x - g) <= 0.25 * room) & (x.real >= lo) & (x.real <= top)
    for i in range(g.size):  # two guesses on one root: neither is trusted
        if good[i]:
            same = good & (np.abs(x - x[i]) <= 1e-7 * np.abs(x[i]))
            if same.sum() > 1:
                good[same] = False
    windows = []
    first = good.copy()

    def at(k):  # where root k is: refined if it was trusted, else its guess
        return x[k].real if first[k] else g[k].real

    i = 0
    while i < g.size:  # each run of untrusted roots, with its trusted neighbours, to midway
        if first[i]:  # between them and the next trusted roots (clear of every known root)
            i += 1
            continue
        j = i
        while j + 1 < g.size and not first[j + 1]:
            j += 1
        lo_i, hi_j = i - 1, j + 1  # the neighbours join the window and are found again
        if lo_i >= 0:
            good[lo_i] = False
        if hi_j < g.size:
            good[hi_j] = False
        a = 0.5 * (at(lo_i - 1) + at(lo_i)) if lo_i >= 1 else lo
        b = 0.5 * (at(hi_j) + at(hi_j + 1)) if hi_j + 1 < g.size else top
        windows.append((a, b))
        i = hi_j + 1
    trusted = [complex(v) for v in x[good]]
    # a count at an end that is not the trusted roots' there makes that end a window
    known = np.array(trusted, dtype=complex)
    for (a, b, n_grid, delta), vals in at_ends:
        if any(wa <= a and b <= wb for wa, wb in windows):
            continue
        inside = int(np.sum((known.real >= a) & (known.real <= b) & (np.abs(known.imag) < delta)))
        n, reliable = count_roots(fun, a, b, n_grid, delta, values=vals, cluster=cluster)
        if not reliable or n != inside:
            windows.append((a, b))
    if not windows:
        return np.sort_complex(x)
    return _recount(fun, trusted, windows, lo, top, min_delta, cluster, seeds, max_samples,
                    found=x[ok], starts=g)


def mode_shape(system: BladeSystem, root):
    """State along the span and the unknown vector (z_f(0), angles) at a root."""
    states, u, s = mode_shapes(system, np.array([root]))
    return states[0], u[0], s[0]


#: A root takes its shape from a recorded march (``RecordedMarch``) at a point this close
#: (relative): the secant's last step from there, and far below what moves a shape.
REUSE_TOL = 1e-9


def mode_shapes(system: BladeSystem, roots, recorded=None):
    """Batched :func:`mode_shape`: states (n, n_edges, 10), unknowns u (n, k) and the
    singular values (n, k) of the march's root system at each root (null vector = last),
    the states recovered along the span by back-substitution (``BladeSystem.states``).
    A root repeated j times in ``roots`` (``roots.multiplicity``: a null space of that
    dimension) takes the j smallest singular vectors, one each, turned into the basis
    that separates flap from lag and torsion (:func:`_separate`).  The roots are taken in
    chunks that keep the march's record within ``BladeSystem.MARCH_BYTES`` (equal roots
    together)."""
    roots = np.asarray(roots)
    if recorded is not None and recorded.points is not None and roots.size \
            and np.unique(roots).size == roots.size:
        pts = recorded.points
        d = np.abs(roots[:, None] - pts[None, :])
        k = np.argmin(d, axis=1)
        near = d[np.arange(roots.size), k] <= REUSE_TOL * np.maximum(np.abs(roots), 1.0)
        if np.any(near) and np.unique(k[near]).size == int(np.sum(near)):
            states, u, s = _shapes(system, recorded.march, pts)
            out = [states[k], u[k], s[k]]
            if not np.all(near):
                rest = mode_shapes(system, roots[~near])
                for j in range(3):
                    out[j][~near] = rest[j]
            return tuple(out)
    chunk = system.march_chunk(record=True)
    if roots.size > chunk:
        ends = [i for i in range(1, roots.size) if roots[i] != roots[i - 1]] + [roots.size]
        parts, begin = [], 0
        for end in ends:  # the end of a run of equal roots closes a full chunk
            if end - begin >= chunk or end == roots.size:
                parts.append((begin, end))
                begin = end
        out = [_mode_shapes(system, roots[a:b]) for a, b in parts]
        return tuple(np.concatenate([o[j] for o in out]) for j in range(3))
    return _mode_shapes(system, roots)


def _mode_shapes(system, roots):
    return _shapes(system, system.march(roots, record=True), roots)


def _shapes(system, m, roots):
    """The shapes of ``roots`` from their recorded march ``m`` (see :func:`mode_shapes`)."""
    _, s, vh = np.linalg.svd(m.M)
    w = vh[:, -1, :].conj()
    groups = []
    i = 0
    while i < roots.size:  # runs of equal roots
        j = i + 1
        while j < roots.size and roots[j] == roots[i]:
            j += 1
        if j - i > 1:
            # the null space from the first one's SVD: each copy's matrix is the same only
            # to round-off (batched BLAS), and the singular vectors of a repeated singular
            # value are any basis of its space, so copies' own vectors need not be orthogonal
            w[i:j] = vh[i, -(j - i):, :][::-1].conj()
            groups.append(np.arange(i, j))
        i = j
    states, u = system.states(m, w), m.unknowns(w)
    for group in groups:
        states[group], u[group] = _separate(system, states[group], u[group])
    return states, u, s


def _separate(system, states, u):
    """The shapes of one repeated root in the basis that diagonalises the flap energy
    against the blade's whole kinetic energy (a generalised Hermitian eigenproblem on
    the null space, smallest flap share first).

    Any basis of the null space is a set of mode shapes of the root; which one LAPACK's
    SVD returns is round-off (for a uniform blade of equal flap and lag stiffness at rest
    it may be any two mixtures of the flap and the lag shape).  This
    basis is the pure flap and pure lag shape whenever the two are uncoupled, and the
    shapes are linear in the null vector, so the same combination turns ``states`` and
    ``u``.  A group whose blade energy form is singular (a shape with no blade motion)
    is left as it came."""
    from scipy.linalg import eigh

    mass, ip = system.blade.inertia_weights(system.edges)
    h = 0.5 * np.diff(system.edges)

    def gram(weight, col):
        y = states[:, :, col]
        prod = weight * np.conj(y)[:, None, :] * y[None, :, :]
        return np.sum((prod[..., 1:] + prod[..., :-1]) * h, axis=-1)

    flap = gram(mass, 0)
    total = flap + gram(mass, 1) + gram(ip, 4)
    ev = np.linalg.eigvalsh(total)
    if ev[0] <= 1e-12 * ev[-1]:
        return states, u
    _, v = eigh(flap, total)
    return np.einsum("ij,i...->j...", v, states), np.einsum("ij,i...->j...", v, u)


def _blade_energies(system, x, states):
    """Kinetic-energy integrals of flap, lag and torsion of modes ``states`` (n, edges,
    10) over the span (trapezoidal rule on the edges): three arrays (n,)."""
    m, ip = system.blade.inertia_weights(x)
    h = 0.5 * np.diff(x)

    def integral(y):
        return np.sum((y[:, 1:] + y[:, :-1]) * h, axis=1)

    return (
        integral(m * np.abs(states[:, :, 0]) ** 2),
        integral(m * np.abs(states[:, :, 1]) ** 2),
        integral(ip * np.abs(states[:, :, 4]) ** 2),
    )


def _absorber_energy(system, states, u, edges=None):
    """The absorbers' kinetic-energy measure of modes ``states`` (n, edges, 10) with
    unknowns ``u`` (n, k), and each free angle's |l theta|^2: ((n,), {(absorber, angle):
    (n,)}) (``edges``: each absorber's edge index, if the caller has them)."""
    absorber = np.zeros(states.shape[0])
    angle_energy = {}
    for j, a in enumerate(system.absorbers):
        e = system.edge_of(a.station) if edges is None else edges[j]
        zd = states[:, e, :5]
        th = u[:, system.angle_columns[j]]
        # displacement of the mass: hinge motion plus rod swing (absorbers.blocks)
        dx = -a.y * zd[:, 3] - a.z * zd[:, 2]
        dy = zd[:, 1] - a.z * zd[:, 4] + a.axial * zd[:, 3]
        dz = zd[:, 0] + a.y * zd[:, 4] + a.axial * zd[:, 2]
        if a.kind == "mass" and np.any(a.inertia):  # its rotary inertia: r^H J r
            r = np.stack([zd[:, 4], -zd[:, 2], zd[:, 3]], axis=1)
            absorber += np.real(np.einsum("ni,ij,nj->n", np.conj(r), a.inertia, r))
        for c, name in enumerate(a.absorber.angles):
            t = th[:, c]
            if name == "theta1":
                dx, dy = dx - a.length * a.s1 * t, dy - a.length * a.c1 * t
            else:
                dz = dz + a.length * t
            angle_energy[(a.name, name)] = np.abs(a.length * t) ** 2
        absorber += a.mass * (np.abs(dx) ** 2 + np.abs(dy) ** 2 + np.abs(dz) ** 2)
    return absorber, angle_energy


def shape_signature(system, mode, grid):
    """A mode's kinetic-energy-weighted shape on a fixed spanwise grid (w, v, phi and the
    pendulum swings): the vector the modal assurance criterion compares."""
    blade = system.blade
    m, ip = blade.inertia_weights(grid)
    parts = []
    for comp, wgt in ((0, np.sqrt(m)), (1, np.sqrt(m)), (4, np.sqrt(ip))):
        re = np.interp(grid, mode.x, mode.shape[:, comp].real)
        im = np.interp(grid, mode.x, mode.shape[:, comp].imag)
        parts.append(wgt * (re + 1j * im) * math.sqrt(grid[1] - grid[0]))
    for a in system.absorbers:
        for name in a.absorber.angles:
            th = mode.pendulum_angles[a.name][name]
            parts.append(np.array([math.sqrt(a.mass) * a.length * th]))
    return np.concatenate(parts)


def mac(a, b):
    """Modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2) of two signatures."""
    den = np.vdot(a, a).real * np.vdot(b, b).real
    return abs(np.vdot(a, b)) ** 2 / den if den > 0 else 0.0


#: Two roots closer than this (relative) whose shapes have a MAC above DUPLICATE_MAC are
#: one mode found twice.
DUPLICATE_GAP, DUPLICATE_MAC = 1e-6, 0.99


def _distinct(system, modes):
    """The modes without a mode reported twice: neighbours closer than DUPLICATE_GAP
    whose shapes agree (MAC > DUPLICATE_MAC) are one root found twice."""
    if len(modes) < 2:
        return modes
    grid = np.linspace(0.0, system.blade.span, 41)
    keep = [modes[0]]
    for m in modes[1:]:
        prev = keep[-1]
        if (
            abs(m.frequency - prev.frequency) <= DUPLICATE_GAP * max(abs(m.frequency), 1.0)
            and mac(shape_signature(system, m, grid), shape_signature(system, prev, grid))
            > DUPLICATE_MAC
        ):
            continue
        keep.append(m)
    return keep


def modal_analysis(
    system: BladeSystem,
    max_frequency: float | None = None,
    guesses: np.ndarray | None = None,
    speed_step: float | None = None,
) -> ModalResult:
    """
    Natural frequencies, shapes, labels and pendulum angles in the band.

    ``guesses``: roots at a nearby rotor speed (``speed_step`` rad/s away) to continue
    from (see natural_frequencies).
    """
    recorder = RecordedMarch(system)
    roots = natural_frequencies(system, max_frequency, guesses=guesses, speed_step=speed_step,
                                recorder=recorder)
    x = system.edges
    modes = []
    shares_by_angle = {}
    all_states, all_u, all_s = (
        mode_shapes(system, roots, recorder) if len(roots) else (None, None, None)
    )
    energies = _blade_energies(system, x, all_states) if len(roots) else None
    absorber_edges = [system.edge_of(a.station) for a in system.absorbers]
    blade_mass = system.blade.total_mass
    if len(roots):
        bad = np.flatnonzero((all_s[:, -1] > 1e-6 * all_s[:, 0]) & (all_s[:, -1] > 0))
        if bad.size:  # not a clean root: the determinant vanished without a null vector
            r, sv = roots[bad[0]], all_s[bad[0]]
            raise SolverError(
                f"root {r:.6g} rad/s has no null vector (s_min/s_max={sv[-1]/sv[0]:.2e})"
            )
        # every mode at once: its generalised mass, scaled to one, the largest
        # displacement turned real and positive
        flaps, chords, torss = energies
        absorbers, angle_energies = _absorber_energy(system, all_states, all_u, absorber_edges)
        gms = flaps + chords + torss + absorbers
        tiny = 1e-24 * blade_mass * np.sum(np.abs(all_u) ** 2, axis=1)
        scales = np.empty(len(roots))
        massive = gms > tiny
        scales[massive] = 1.0 / np.sqrt(gms[massive])
        for i in np.flatnonzero(~massive):
            scales[i] = 1.0 / max(np.max(np.abs(all_u[i, 5:])), 1e-300)
        disp = np.concatenate([all_states[:, :, 0], all_states[:, :, 1]], axis=1)
        big = disp[np.arange(len(roots)), np.argmax(np.abs(disp), axis=1)]
        mag = np.abs(big)
        phases = np.where(mag > 0, np.conj(big) / np.where(mag > 0, mag, 1.0), 1.0)
        all_states = all_states * scales[:, None, None] * phases[:, None, None]
        all_u = all_u * scales[:, None] * phases[:, None]
    for i, r in enumerate(roots):
        states, u = all_states[i], all_u[i]
        flap, chord, tors = float(flaps[i]), float(chords[i]), float(torss[i])
        absorber, gm = float(absorbers[i]), float(gms[i])
        angle_energy = {key: float(e[i]) for key, e in angle_energies.items()}
        g = gm if gm > 0 else 1.0  # a massless absorber's own mode carries no energy
        shares = {
            "flap": flap / g,
            "chord": chord / g,
            "torsion": tors / g,
            "absorbers": absorber / g,
        }
        label = "FCT"[int(np.argmax([flap, chord, tors]))]
        angles = {}
        for j, a in enumerate(system.absorbers):
            vals = {nm: complex(u[c]) for nm, c in zip(a.absorber.angles, system.angle_columns[j])}
            angles[a.name] = vals
        # mass-independent measure of how much of the mode is the rod's swing:
        # |l theta|^2 against the blade's mean-square displacement
        msq = (flap + chord + tors) / blade_mass
        mode = Mode(
            frequency=float(r.real),
            frequency_imag=float(r.imag),
            label=label,
            pendulum_mode=False,
            energy_shares=shares,
            pendulum_angles=angles,
            x=x.copy(),
            shape=states,
        )
        shares_by_angle[id(mode)] = {
            key: (e / (e + msq) if e + msq > 0 else 0.0) for key, e in angle_energy.items()
        }
        modes.append(mode)
    # a root found twice is one mode; then the paper's PM: one mode per free angle whose
    # uncoupled frequency lies in the band, assigned (each mode at most once) to maximise
    # the rod-swing measure
    modes = _distinct(system, modes)
    lo_band, top_band = _band(system, max_frequency)
    keys = []
    for a in system.absorbers:
        p1, p2 = a.pendulum_frequencies
        for name in a.absorber.angles:
            wp = p1 if name == "theta1" else p2
            if (
                wp is not None and lo_band <= wp <= top_band
            ):  # at rest a pendulum's own mode is at 0
                keys.append((a.name, name))
    if keys and modes:
        score = np.array([[shares_by_angle[id(m)].get(k, 0.0) for m in modes] for k in keys])
        rows, cols = linear_sum_assignment(-score)
        for c in cols:
            modes[int(c)].pendulum_mode = True
    pend = {}
    for a in system.absorbers:
        p1, p2 = a.pendulum_frequencies
        if a.kind != "mass":
            pend[a.name] = {"omega_p1": p1, "omega_p2": p2}
    top = system.max_frequency if max_frequency is None else float(max_frequency)
    return ModalResult(
        rotor_speed=system.rotor_speed,
        max_frequency=top,
        modes=modes,
        pendulum_frequencies=pend,
        roots=np.array([complex(m.frequency, m.frequency_imag) for m in modes]),
        entering=entering_roots(system, lo_band),
    )
