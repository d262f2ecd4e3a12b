"""The blade-plus-absorbers system at one rotor speed: the clamped-free problem.

The span is cut at the table's steps, every absorber and load station into pieces, and
each piece into Magnus segments by the local wavenumber (``field.FieldSegments``; a segment
may span table breakpoints, whose kinks its moments integrate); point relations act
between them (the product rule of eq. 20).  A frequency march multiplies the segments
between two stops (absorbers, loads, factorisations) as one interpolated group propagator
(``_group_steps``).
Instead of forming [P] (singular at the pendulum frequencies) the pendulum angles are
unknowns, so that nothing divides by a1 or a2 (eq. 9).

Why not the plain transfer matrix: the clamped root fixes five of the ten state
components, and marched to the tip the five columns all turn towards the fastest growing
(evanescent) solution, whose growth exp(int k_e dx) follows the centrifugal tension; the
tip conditions are then a determinant of nearly parallel columns, and at a few times the
design speed no digit is left (docs/notes/numerics-at-speed.md).

The formulation (Godunov's orthonormalisation with Conte's particular solution; Conte,
SIAM Review 8 (1966) 309; Ascher, Mattheij & Russell (1988) ch. 6), marched from the free
tip to the clamped root so that the root loads are read where the march ends:

* at the tip z_f(R) = 0, so the state is z = Y w with Y = [I5; 0] and w the five tip
  displacements (balanced coordinates z = D z~, ``FieldSegments.scale``);
* each segment carries Y back by exp(-Omega^[6]); a point load at x_f is the jump
  z^L = z^R - f (eqs. 25-27), a distributed load adds -int Phi(a, s) f(s) ds;
* at an absorber the jump z_f^L = z_f^R - (B_z z_d + B_t theta) brings new unknowns theta
  (its free angles): they become new columns, and the stack gains their pendulum equations
  (E_z z_d + E_t theta = 0, eqs. 5, 6 with the notes' corrections) and observation rows
  (theta itself), so the stack S = [Y; C; H] always has full column rank;
* every few segments the stack is orthonormalised, S = Q R (Householder, diag R real > 0),
  the coordinates change to w' = R w, and the particular columns lose their projection on
  span(Q) (their coefficients go into w');
* at the root z_d(0) = 0 and the pendulum equations give the square system M w = rhs,
  and the root loads z_f(0) and the angles are the stack's force and observation rows
  applied to w.

det M is the analytic frequency determinant divided by the positive product of the
det R: the same zeros, the same signs of its real and imaginary parts, no poles, bounded
by one, continuous in omega -- and well conditioned however large the growth.  The forced
response uses the same march (one column per load case).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import copy
import math

import numpy as np
from typing import Iterable, Sequence, TYPE_CHECKING

from .absorbers import AbsorberAtStation
from .errors import ConfigError
from .field import FieldSegments, local_wavenumber
from .loads import LoadCase

if TYPE_CHECKING:  # annotations only: no import at run time (no cycle)
    from .absorbers import Absorber
    from .blade import Blade

#: Magnus-6 step in units of the local wavenumber.  Doubling the segments moves the paper
#: cases' frequencies below 450 rad/s by at most 7.6e-7 with 0.8, 1.0e-7 with 0.55 and
#: 5.5e-8 with 0.5 at 200 rad/s (5e-9 at the design speed), measured; 0.5 keeps a margin
#: of two to the 1e-7 target (test_convergence).
STEP_PER_WAVENUMBER = 0.5
MIN_SEGMENTS_PER_PIECE = 2
#: Orthonormalise once the growth of the fastest evanescent solution since the last
#: factorisation reaches this factor (docs/notes/numerics-at-speed.md: keep it about
#: 1e3), so that the columns stay within a condition number of about that between two
#: factorisations.
MAX_GROWTH_BETWEEN_QR = 1e3
#: The most Magnus segments a model may have (work budget): memory and time of a sweep
#: grow with it; a model that would need more is refused with the rule.
MAX_SEGMENTS = 4000


class BudgetError(ConfigError):
    """A model whose work exceeds the budget (too many segments or evaluations)."""


@dataclass
class March:
    """What the stabilized march gives at n sweep points (frequencies, or rotor speeds of
    a model swept over Omega), k unknowns, c load cases.

    M (n, k, k), rhs (n, k, c): the root conditions and pendulum equations, M w = rhs;
    root (n, 5, k), root_p (n, 5, c): the root state forces z_f(0) = root w + root_p
    (m_x, m_z, m_y, -v_y, -v_z; N m and N);
    angles (n, k-5, k), angles_p (n, k-5, c): the pendulum angles [rad] (absorber order).
    """

    M: np.ndarray
    rhs: np.ndarray
    root: np.ndarray
    root_p: np.ndarray
    angles: np.ndarray
    angles_p: np.ndarray
    records: list = field(default=None, repr=False)

    def unknowns(self, w):
        """u = (z_f(0), angles) for coordinates ``w`` (n, k) or (n, k, c)."""
        if w.ndim == 2:
            return np.concatenate(
                [np.einsum("nij,nj->ni", self.root, w), np.einsum("nij,nj->ni", self.angles, w)],
                axis=1,
            )
        return np.concatenate(
            [self.root @ w + self.root_p, self.angles @ w + self.angles_p], axis=1
        )


def _check_coned(blade):
    """A coned blade (``Blade.precone``) is modelled without cg offsets: refuse them in one
    line (its absorbers are taken as they are: ``AbsorberAtStation``)."""
    deg = math.degrees(blade.precone)
    if np.any(blade.cg_offset != 0.0):
        raise ConfigError(
            "blade.precone_deg", deg, "is modelled for a blade without cg offset (the coning's "
            "steady flapwise load at an offset centre of mass is not): cg_offset must be 0"
        )


def damping_height(blade: Blade, absorbers: Iterable[Absorber], top: float) -> float:
    """:meth:`BladeSystem.damping_height` of a blade and its absorbers, without the model
    (the work budget counts a damped search's taller contour before anything is built)."""
    g = float(np.max(blade.loss_factor)) if blade.damped else 0.0
    im = math.sin(0.5 * math.atan(g)) * top
    for a in absorbers:
        c = a.hinge_damping
        if c > 0.0 and a.angles and a.mass > 0.0:
            im = max(im, c / (2.0 * a.mass * a.length**2))
    return min(BladeSystem.DAMPED_MARGIN * im, 0.5 * top) if im > 0.0 else 0.0


class BladeSystem:
    """
    Blade and absorbers, ready to be swept over frequency or over rotor speed.

    The constructor's arguments:
        blade: a :class:`~rotor_pendulum_ros.core.blade.Blade`.
        absorbers: iterable of :class:`~rotor_pendulum_ros.core.absorbers.Absorber`.
        rotor_speed: Omega [rad/s], >= 0 (with ``excitation``: the largest Omega the
            segmentation must resolve).
        max_frequency: top of the frequency band the segmentation must resolve [rad/s].
        extra_stations: more cut points (load stations) [m].
        refinement: multiplies the segment count (2 doubles it; for convergence checks).
        excitation: None to sweep over omega at the fixed ``rotor_speed``; or (a, b) to
            sweep over the rotor speed with the excitation omega^2 = a + b Omega^2 (a
            harmonic N: (0, N^2); a fixed frequency w0: (w0^2, 0)) -- the node's case,
            where every rotor-speed message is a new point of the same model.
        budget_key: the parameter named when the model exceeds :data:`MAX_SEGMENTS`
            (default: the one that drives the segment count).
    """

    @classmethod
    def count_segments(cls, *args, **kwargs) -> int:
        """
        Return the segments a model of these arguments would have (BudgetError beyond the budget).

        Without building it: a fraction of a millisecond.
        """
        self = cls.__new__(cls)
        self._count_only = True
        self.__init__(*args, **kwargs)
        return self.segment_count

    def __init__(
        self,
        blade: Blade,
        absorbers: Iterable[Absorber] = (),
        rotor_speed: float = 0.0,
        max_frequency: float = 500.0,
        extra_stations: Iterable[float] = (),
        refinement: float = 1.0,
        excitation: tuple | None = None,
        budget_key: str | None = None,
    ) -> None:
        if (
            isinstance(rotor_speed, bool)
            or not isinstance(rotor_speed, (int, float, np.floating))
            or not math.isfinite(rotor_speed)
        ):
            raise ConfigError("rotor_speed", rotor_speed, "must be a finite number")
        if rotor_speed < 0.0:
            raise ConfigError("rotor_speed", rotor_speed, "must be >= 0 rad/s")
        if not (math.isfinite(max_frequency) and max_frequency > 0.0):
            raise ConfigError("max_frequency", max_frequency, "must be > 0 rad/s")
        self.blade = blade
        self.rotor_speed = float(rotor_speed)
        #: a callable raising ``errors.Cancelled`` to give up a long computation (checked at
        #: every march: a modal analysis makes tens of them)
        self.cancel = None
        self.excitation = (
            None if excitation is None else (float(excitation[0]), float(excitation[1]))
        )
        if self.excitation is not None:
            a, b = self.excitation
            max_frequency = max(
                float(max_frequency), math.sqrt(max(a + b * self.rotor_speed**2, 0.0))
            )
        self.max_frequency = float(max_frequency)
        self.budget_key = budget_key
        absorbers = list(absorbers)
        names = [a.name for a in absorbers]
        if len(set(names)) != len(names):
            raise ConfigError("absorbers.names", names, "absorber names must be unique")
        self.absorbers = [AbsorberAtStation(a, blade, self.rotor_speed) for a in absorbers]
        # unknowns u = (z_f(0), angles of each absorber in order); rows of the stack:
        # 10 state rows, then each absorber's pendulum equations, then its angles
        self.angle_columns = []
        col = 5
        for a in self.absorbers:
            self.angle_columns.append(list(range(col, col + a.n_angles)))
            col += a.n_angles
        self.n_unknowns = col
        if blade.precone:
            _check_coned(blade)
        for s in extra_stations:
            if not (0.0 <= s <= blade.span):
                raise ConfigError(
                    "load.station", s, f"must lie on the blade, 0 <= x <= {blade.span} m"
                )
        # segments end at the root, the tip, steps of the tables, absorbers and load
        # stations; other table breakpoints lie inside segments (field._gauss_values)
        cuts = (
            {0.0, blade.span}
            | set(blade.steps.tolist())
            | {a.station for a in self.absorbers}
            | {float(s) for s in extra_stations}
        )
        cuts = np.array(sorted(cuts))
        self._build_segments(cuts, refinement)

    # -- construction -------------------------------------------------------------
    def tension_per_omega2(self, x: float | np.ndarray) -> np.ndarray:
        """T(x)/Omega^2 [kg m]: eq. (18) plus eq. (19) for the absorbers outboard."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        tau = self.blade.centrifugal_integral(x)
        g = self.blade.precone
        if g:  # a coned blade: the centrifugal field's axial part (Blade.precone)
            c, s = math.cos(g), math.sin(g)
            tau = tau * (c * c)
            for a in self.absorbers:
                tau = tau + np.where(x < a.station, a.mass * (a.x0 * c * c - a.z0 * s * c), 0.0)
            return tau
        for a in self.absorbers:
            tau = tau + np.where(x < a.station, a.mass * a.x0, 0.0)
        return tau

    def tension(self, x: float | np.ndarray, rotor_speed: float | None = None) -> np.ndarray:
        """Centrifugal tension T(x) [N] at ``rotor_speed`` (default: the model's)."""
        W = self.rotor_speed if rotor_speed is None else rotor_speed
        return W * W * self.tension_per_omega2(x)

    def _pieces(self, cuts, refinement):
        """The pieces between cuts and how many segments each needs: (a, b, probe points,
        local wavenumbers, cumulative wavenumber integral, counts; the middle three a list
        per piece).  A piece may span table breakpoints (``field._gauss_values``
        integrates across them); they are probe points, so the grading sees the
        properties' variation."""
        blade = self.blade
        a, b = cuts[:-1], cuts[1:]
        keep = (b - a) > 1e-12 * blade.span
        a, b = a[keep], b[keep]
        bp = blade.breakpoints
        probes = []
        for ai, bi in zip(a, b):
            inner = bp[(bp > ai) & (bp < bi)]
            pr = np.union1d(np.linspace(ai, bi, 17), inner)
            pr[0], pr[-1] = ai, bi
            probes.append(pr)
        xs = np.concatenate(probes)
        # the piece's own side of a step at its ends (a step is always a cut): the interval
        # left of each piece's last probe, right of the others
        last = np.concatenate([np.arange(p.size) == p.size - 1 for p in probes])
        k = np.where(
            last, blade.interval_index(xs, side="left"), blade.interval_index(xs, "right")
        )
        kap_all = local_wavenumber(
            blade,
            xs,
            k,
            self.rotor_speed,
            self.tension(xs),
            self.max_frequency,
            reduce=False,
        )
        kap, cum, counts, pos = [], [], [], 0
        for pr in probes:
            kp = kap_all[pos: pos + pr.size]
            pos += pr.size
            c = np.concatenate([[0.0], np.cumsum(0.5 * (kp[1:] + kp[:-1]) * np.diff(pr))])
            kap.append(kp)
            cum.append(c)
            # a float: a stiffness tiny against its mass makes the wavenumber overflow (inf)
            counts.append(max(float(MIN_SEGMENTS_PER_PIECE), c[-1] / STEP_PER_WAVENUMBER))
        return a, b, probes, kap, cum, np.ceil(np.array(counts, dtype=float) * refinement)

    def _build_segments(self, cuts, refinement):
        """Graded segments: in each piece between cuts, edges at equal increments of the
        integral of the local wavenumber (tension falls outboard); the count is checked
        against the work budget before anything is allocated."""
        blade = self.blade
        a, b, probe, kap, cum, counts = self._pieces(cuts, refinement)
        total = float(np.sum(counts))
        if not total <= MAX_SEGMENTS:  # also inf and NaN
            self._refuse(total, a.size, refinement)
        if getattr(self, "_count_only", False):
            self.segment_count = int(total)
            return
        counts = counts.astype(int)
        edges = [np.array([cuts[0]])]
        for i in range(a.size):
            inner = np.interp(np.linspace(0.0, cum[i][-1], counts[i] + 1)[1:-1], cum[i], probe[i])
            edges.append(np.concatenate([inner, [b[i]]]))
        self.edges = np.concatenate(edges)
        interval = blade.interval_index(0.5 * (self.edges[:-1] + self.edges[1:]))
        kappa_max = max(1.0 / blade.span, max((float(k.max()) for k in kap), default=0.0))
        if self.excitation is None:
            self.line = (self.rotor_speed**2, 0.0, 0.0, 1.0)
        else:
            self.line = (0.0, self.excitation[0], 1.0, self.excitation[1])
        s_ref = self.max_frequency**2 if self.excitation is None else self.rotor_speed**2
        self.segments = FieldSegments(
            blade,
            self.edges,
            interval,
            self.tension_per_omega2,
            self.line,
            kappa=kappa_max,
            s_ref=max(s_ref, 1e-12),
            s_range=(0.0, max(s_ref, 1e-12)),
            reverse=True,
        )
        self._group_cache = {}  # stops -> the group propagators' interpolant (None: missed)
        # which absorbers act at which edge; the stack's rows of each absorber
        self._edge_index = {}
        p = self.n_unknowns - 5
        self._rows = []
        off = 0
        for j, ab in enumerate(self.absorbers):
            e = int(np.argmin(np.abs(self.edges - ab.station)))
            self._edge_index.setdefault(e, []).append(j)
            self._rows.append((10 + off, 10 + p + off))
            off += ab.n_angles
        self._qr_after = self._qr_schedule(kappa_max)
        self._row_scale = self._pendulum_row_scales()

    def _pendulum_row_scales(self):
        """The pendulum equations' row scales: a constant each (the rows stay polynomial
        in omega and Omega), 1 / (l max(Omega^2, omega_top^2))."""
        W2 = max(self.rotor_speed**2, self.max_frequency**2, 1e-300)
        return [1.0 / (max(ab.length, 1e-300) * W2) for ab in self.absorbers]

    def at_speed(
        self, rotor_speed: float, interpolant: object = None, samples: np.ndarray | None = None
    ) -> BladeSystem:
        """
        Return this model at another rotor speed with the same segments.

        Balancing and factorisation schedule (what ``core.family`` serves; a model swept over omega
        only): the absorbers, the field's line and the row scales of that speed; ``interpolant``:
        the segment propagators' interpolant there, or ``samples``: their values at the segments'
        ``sample_points``, if the caller has them.
        """
        if self.excitation is not None:
            raise ValueError("at_speed: a model swept over rotor speed has no other speed")
        W = float(rotor_speed)
        s = copy.copy(self)
        s.rotor_speed = W
        s.cancel = None
        s.absorbers = [AbsorberAtStation(a.absorber, self.blade, W) for a in self.absorbers]
        s.line = (W * W, 0.0, 0.0, 1.0)
        s.segments = self.segments.on_line(s.line, interpolant=interpolant, samples=samples)
        s._row_scale = s._pendulum_row_scales()
        s._group_cache = {}
        return s

    #: the contour's half height over the largest imaginary part a damped root may have
    DAMPED_MARGIN = 1.5

    def damping_height(self, top: float) -> float:
        """
        Half height [rad/s] of a contour that holds every damped root of the band.

        DAMPED_MARGIN times the larger of sin(atan(g)/2) ``top`` (structural damping g: omega^2 =
        omega_0^2 (1 + i g) for a purely elastic mode, less with centrifugal stiffness) and c / (2
        M l^2) (a hinge damper: the uncoupled pendulum's roots i c/(2 M l^2) +- sqrt(omega_p^2 -
        (c/(2 M l^2))^2)), at most half the band; 0 without damping. Roots further from the real
        axis (a pendulum damped past about critical) are not reported.
        """
        return damping_height(self.blade, [a.absorber for a in self.absorbers], top)

    def _qr_schedule(self, kappa_max):
        """Segments after which the march orthonormalises: where the growth of the fastest
        evanescent solution, exp(int k_e dx) with k_e^2 = t + sqrt(t^2 + m omega^2/EI),
        t = T/2EI (a locally uniform tensioned beam) at the band's top, reaches
        MAX_GROWTH_BETWEEN_QR since the last factorisation (marching from the tip)."""
        b = self.blade
        x = self.segments.nodes[:, 1]
        ei = np.minimum(b.value("ei_flap", x), b.value("ei_chord", x))
        t = np.abs(self.tension(x)) / (2.0 * ei)
        ke = np.sqrt(t + np.sqrt(t * t + b.value("mass", x) * self.max_frequency**2 / ei))
        g = ke * self.segments.h
        out, acc = set(), 0.0
        for s in range(self.segments.count - 1, -1, -1):
            acc += g[s]
            if acc >= math.log(MAX_GROWTH_BETWEEN_QR) - (g[s - 1] if s else 0.0):
                out.add(s)
                acc = 0.0
        out.add(0)
        return out

    def _refuse(self, total, pieces, refinement):
        """BudgetError naming the parameter that drives the segment count."""
        if not math.isfinite(total):
            self._refuse_unresolvable()
        key = self.budget_key
        if key is None:
            if pieces * MIN_SEGMENTS_PER_PIECE * refinement > MAX_SEGMENTS:
                key = "blade.stations"
            elif self.excitation is not None:
                key = "excitation"
            else:
                key = "max_frequency"
        value = {
            "blade.stations": f"{pieces} table intervals",
            "max_frequency": self.max_frequency,
            "rotor_speed": self.rotor_speed,
        }.get(key, f"{self.max_frequency:g} rad/s at Omega = {self.rotor_speed:g} rad/s")
        raise BudgetError(
            key,
            value,
            f"the model would need {int(total)} Magnus segments (band to "
            f"{self.max_frequency:g} rad/s at Omega = {self.rotor_speed:g} rad/s); the work "
            "budget "
            f"is {MAX_SEGMENTS}",
        )

    def _refuse_unresolvable(self):
        """BudgetError on the stiffness whose local wavenumber overflows (EI or GJ tiny
        against the mass or inertia it carries: EI 1e-300 under 1e5 kg/m)."""
        b = self.blade
        w2 = self.max_frequency**2 + self.rotor_speed**2
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            ratio = {
                "blade.ei_flap": np.max(w2 * b.mass / b.ei_flap),
                "blade.ei_chord": np.max(w2 * b.mass / b.ei_chord),
                "blade.gj": np.max(w2 * (b.mk1_sq + b.mk2_sq + b.mass * b.cg_offset**2) / b.gj),
            }
        key = max(ratio, key=lambda k: ratio[k] if np.isfinite(ratio[k]) else math.inf)
        name = key.split(".")[1]
        raise BudgetError(
            key,
            f"min {float(np.min(getattr(b, name))):g}",
            "too small for the mass it carries: the local wavenumber overflows, so no "
            f"number of Magnus segments resolves the band (the work budget is {MAX_SEGMENTS})",
        )

    def points(self, values: np.ndarray) -> np.ndarray:
        """(s, omega, Omega) of sweep values: frequencies, or rotor speeds with an excitation."""
        v = np.atleast_1d(np.asarray(values))
        if self.excitation is None:
            om = v.astype(complex)
            return om * om, om, np.full(om.shape, self.rotor_speed)
        W = v.astype(float)
        a, b = self.excitation
        om = np.sqrt(np.maximum(a + b * W * W, 0.0)).astype(complex)
        return W * W, om, W

    def edge_of(self, station: float, exact: bool = False) -> int:
        """Index of the segment edge at ``station`` (nearest; ``exact`` demands a cut)."""
        e = int(np.argmin(np.abs(self.edges - station)))
        if exact and abs(self.edges[e] - station) > 1e-9 * self.blade.span:
            raise ConfigError(
                "load.station",
                station,
                "is not a cut of this model: build it with extra_stations=[...]",
            )
        return e

    def _distributed_terms(self, sv, distributed):
        """The particular part of eq. (24) over each segment, carried back to its start:
        -h sum_i w_i Phi(a, s_i) f(s_i) (balanced), with three Gauss-Legendre nodes s_i
        (sixth order, like the Magnus step) and Phi(a, s_i) the backward Magnus propagator
        from the node to the segment start.  Returns (n, nseg, 10) or None."""
        if not distributed:
            return None
        seg = self.segments
        nodes = seg.nodes  # (nseg, 3)
        f = np.zeros((seg.count, 3, 10), dtype=complex)
        for d in distributed:
            f += d.density(nodes.ravel()).reshape(seg.count, 3, 10)
        f = f / seg.scale[None, None, :]
        active = np.where(np.any(f != 0, axis=(1, 2)))[0]
        out = np.zeros((sv.size, seg.count, 10), dtype=complex)
        if active.size == 0:
            return out
        key = (tuple(id(d) for d in distributed),)
        cache = getattr(self, "_dist_cache", None)
        if cache is None or cache[0] != key:
            starts = np.repeat(self.edges[:-1][active], 3)
            ends = nodes[active].ravel()
            sub = FieldSegments(
                self.blade,
                None,
                np.repeat(seg.interval[active], 3),
                self.tension_per_omega2,
                self.line,
                kappa=seg.kappa,
                starts=starts,
                ends=ends,
                scale=seg.scale,
                s_range=seg.s_range,
                reverse=True,
            )
            self._dist_cache = cache = (key, sub, distributed)
        sub = cache[1]
        phi = sub.propagators(sv).reshape(sv.size, active.size, 3, 10, 10)
        w = np.array([5.0, 8.0, 5.0]) / 18.0
        contrib = np.einsum("nsiab,sib,i->nsa", phi, f[active], w)
        out[:, active] = -contrib * seg.h[active][None, :, None]
        return out

    # -- the stabilized march ------------------------------------------------------
    #: largest propagator array of one march call [bytes]: longer sweeps go in chunks
    MARCH_BYTES = 64 * 1024 * 1024

    def march(
        self,
        values: np.ndarray,
        cases: Sequence[LoadCase] = (),
        record: bool = False,
        _final_qr: bool = True,
    ) -> March:
        """
        Carry the solution space from the tip to the root at every sweep value.

        See the module docstring. ``cases``: load cases (one particular column each). With
        ``record`` the states at every edge can be recovered (:meth:`states`). A sweep whose
        propagators would exceed MARCH_BYTES is marched in chunks.
        """
        if self.cancel is not None:
            self.cancel()
        v = np.atleast_1d(np.asarray(values))
        chunk = self.march_chunk(len(cases), record)
        if v.size > chunk and not record:
            parts = [
                self._march(v[i: i + chunk], cases, False, _final_qr)
                for i in range(0, v.size, chunk)
            ]
            return March(
                *(
                    np.concatenate([getattr(p, f) for p in parts])
                    for f in ("M", "rhs", "root", "root_p", "angles", "angles_p")
                ),
                None,
            )
        return self._march(v, cases, record, _final_qr)

    def march_bytes(self, cases: int = 0, record: bool = False) -> int:
        """
        Return the bytes one sweep point of a march holds at its peak.

        The segment propagators (10 x 10 each; the Pade exponential's working copies are
        bounded apart, ``field.EXPM_BYTES``), the solution stack and its products (rows
        10 + 2 p by k = 5 + p unknowns, p the free pendulum angles: a few copies), the
        absorbers' blocks and, with ``record``, every edge's states and every
        factorisation's R.  Many absorbers make the stack, not the propagators, the larger
        part (64 spherical pendulums: 133 unknowns, 0.57 MB a point for the stack alone).
        """
        k = self.n_unknowns
        rows = 10 + 2 * (k - 5)
        nseg = self.segments.count
        c = max(int(cases), 1)
        n = 100 * nseg + 4 * rows * k + 3 * rows * c
        n += sum(4 * (5 + a.n_angles) ** 2 for a in self.absorbers)
        if record:
            n += (nseg + 1) * 10 * (k + c) + len(self._qr_after) * k * (k + c)
        return 16 * n

    def march_chunk(self, cases: int = 0, record: bool = False) -> int:
        """Sweep points a march takes at once within MARCH_BYTES (at least one)."""
        return max(1, int(self.MARCH_BYTES // self.march_bytes(cases, record)))

    def _march(self, values, cases, record, final_qr=True):
        sv, om, Wv = self.points(values)
        n = om.size
        k = self.n_unknowns
        p = k - 5
        cases = [c if isinstance(c, LoadCase) else LoadCase(point=list(c)) for c in cases]
        c = len(cases)
        D = self.segments.scale
        Dd, Df = D[:5], D[5:]
        rows = 10 + 2 * p
        S = np.zeros((n, rows, k), dtype=complex)
        P = np.zeros((n, rows, c), dtype=complex)
        S[:, :5, :5] = np.eye(
            5
        )  # free tip: z_f(R) = 0, z_d(R) = the five unknowns w (Y = [I5; 0])
        active = [5]
        load_at = {}
        for ci, case in enumerate(cases):
            for ld in case.point:
                load_at.setdefault(self.edge_of(ld.station, exact=True), []).append(
                    (ci, ld.vector() / D)
                )
        blocks = []
        for j, a in enumerate(self.absorbers):
            if self.excitation is None:  # one rotor speed: a quadratic in omega
                C0, C1, C2 = a.blocks_polynomial(self._row_scale[j], 0.5 * self.max_frequency)
                B = C0 + om[:, None, None] * C1 + (om * om)[:, None, None] * C2
                Bz, Bt, Ez, Et = B[:, :5, :5], B[:, :5, 5:], B[:, 5:, :5], B[:, 5:, 5:]
            else:
                Bz, Bt, Ez, Et = a.blocks(om, Wv, row_scale=self._row_scale[j])
            blocks.append(
                (
                    Bz * (1.0 / Df)[:, None] * Dd[None, :],
                    Bt * (1.0 / Df)[:, None],
                    Ez * Dd[None, :],
                    Et,
                )
            )
        grouped = None if any(c.distributed for c in cases) else (
            self._group_steps(sv, set(load_at))
        )
        props = self.segments.propagators(sv) if grouped is None else None
        dist = {
            ci: self._distributed_terms(sv, case.distributed)
            for ci, case in enumerate(cases)
            if case.distributed
        }
        records = [] if record else None

        def events(e):
            for j in self._edge_index.get(e, ()):
                Bz, Bt, Ez, Et = blocks[j]
                a0 = active[0]
                kj = self.absorbers[j].n_angles
                zd, pd = S[:, :5, :a0], P[:, :5, :]
                r0, o0 = self._rows[j]
                if kj:
                    S[:, r0: r0 + kj, :a0] = Ez @ zd
                    S[:, r0: r0 + kj, a0: a0 + kj] = Et
                    P[:, r0: r0 + kj, :] = Ez @ pd
                    S[:, o0: o0 + kj, a0: a0 + kj] = np.eye(kj)
                    S[:, 5:10, a0: a0 + kj] = -Bt
                S[:, 5:10, :a0] -= Bz @ zd
                P[:, 5:10, :] -= Bz @ pd
                active[0] = a0 + kj
            for ci, f in load_at.get(e, ()):
                P[:, :10, ci] -= f

        nseg = self.segments.count
        events(nseg)
        if record:
            records.append(
                ("edge", nseg, active[0], S[:, :10, : active[0]].copy(), P[:, :10, :].copy())
            )
        if grouped is not None:
            steps = grouped
            if record:  # the edges inside each group: from its tip side's state (states())
                _, groups, _ = self._groups(set(load_at))
                inner = dict(groups)
                records.append(("points", sv))
        elif record or dist:
            steps = [(s, props[:, s]) for s in range(nseg - 1, -1, -1)]
        else:
            steps = self._steps(props, n, set(load_at))
        for s, T in steps:
            a0 = active[0]
            S[:, :10, :a0] = T @ S[:, :10, :a0]
            if c:
                P[:, :10, :] = T @ P[:, :10, :]
                for ci, d in dist.items():
                    P[:, :10, ci] += d[:, s]
            events(s)
            if s in self._qr_after and (s or final_qr):
                R, coeff = _orthonormalise(S, P, active[0])
                if record:
                    records.append(("qr", R, coeff))
            if record:
                records.append(
                    ("edge", s, active[0], S[:, :10, : active[0]].copy(), P[:, :10, :].copy())
                )
                if grouped is not None and inner[s] - s > 1:
                    records.append(("inner", s, inner[s]))
        p_rows = list(range(10, 10 + p))
        M = np.concatenate([S[:, :5, :], S[:, p_rows, :]], axis=1)
        rhs = -np.concatenate([P[:, :5, :], P[:, p_rows, :]], axis=1)
        root = S[:, 5:10, :] * Df[None, :, None]
        root_p = P[:, 5:10, :] * Df[None, :, None]
        return March(M, rhs, root, root_p, S[:, 10 + p:, :], P[:, 10 + p:, :], records)

    #: below this many sweep points the march multiplies the segments between two stops
    #: (an event or a factorisation) first, in a few batched products: fewer, larger
    #: numpy calls (the march is then bound by call overhead, not arithmetic)
    GROUP_BELOW = 64

    def _groups(self, load_edges=()):
        """The march's stops (edges with an absorber or a load, factorisations, the root)
        and the groups of segments between them: ([(first, end), ...] from the tip, the
        padded index array of their segments, tip side last)."""
        nseg = self.segments.count
        stops = frozenset(set(self._edge_index) | set(self._qr_after) | {0} | set(load_edges))
        cache = self.__dict__.setdefault("_groups_cache", {})
        groups = cache.get(stops)
        if groups is None:
            groups, end = [], nseg
            for s in range(nseg - 1, -1, -1):
                if s in stops:
                    groups.append((s, end))  # segments s .. end-1, applied end-1 first
                    end = s
            L = max(e - b for b, e in groups)
            idx = np.full((len(groups), L), nseg, dtype=int)
            for g, (b, e) in enumerate(groups):
                idx[g, : e - b] = np.arange(b, e)
            cache[stops] = groups = (stops, groups, idx)
        return groups

    @staticmethod
    def _products(props, idx):
        """The products of the segment propagators ``props`` (n, nseg, 10, 10) of each group
        of the padded index array ``idx`` (tip side applied first): (n, groups, 10, 10)."""
        n = props.shape[0]
        eye = np.broadcast_to(np.eye(10, dtype=props.dtype), (n, 1, 10, 10))
        padded = np.concatenate([props, eye], axis=1)
        G = padded[:, idx[:, -1]]
        for j in range(idx.shape[1] - 2, -1, -1):
            G = padded[:, idx[:, j]] @ G
        return G

    #: acceptance of a group propagators' interpolant (relative per entry, as the segments')
    GROUP_TOL = 1e-12

    def _group_steps(self, sv, load_edges=()):
        """The march's steps from the products of the segments between two stops,
        interpolated in s like each segment's propagator (``field.FieldSegments``): each
        product is an entire function of s too, and on the paper's blade ten Chebyshev
        terms reproduce it to 1e-14 as they do one segment (measured), so a march costs
        one propagator per group (3 on the paper blade) instead of one per segment (31).
        None where this does not apply: a point outside the interpolants' domain, a model
        without a sweep range, or an interpolant that misses GROUP_TOL (the march then
        takes the segments)."""
        seg = self.segments
        if seg.s_range is None or not np.all(seg.inside(sv)):
            return None
        stops, groups, idx = self._groups(load_edges)
        if stops not in self._group_cache:
            self._group_cache[stops] = self._group_interpolant(idx)
        P = self._group_cache[stops]
        if P is None:
            return None
        G = P(sv).reshape(sv.size, len(groups), 10, 10)
        return [(b, G[:, g]) for g, (b, _) in enumerate(groups)]

    def _group_interpolant(self, idx):
        """One Chebyshev piece over the sweep range of the groups' products, from the
        segments' propagators at ``sample_points`` (the family's samples, or the segment
        interpolant there); None if its check misses GROUP_TOL."""
        from .field import PROPAGATOR_DEGREE
        from .interpolant import PiecewiseChebyshev, check_error

        seg = self.segments
        G = self._products(seg.sampled(), idx)
        V = G.reshape(G.shape[0], -1)
        shape = (idx.shape[0] * 10, 10)
        err = check_error(V, PROPAGATOR_DEGREE, shape)
        if not err <= self.GROUP_TOL:
            return None
        lo, hi = seg.s_range
        return PiecewiseChebyshev.from_samples(lo, hi, shape, V, PROPAGATOR_DEGREE, err)

    def _steps(self, props, n, load_edges=()):
        """(inner edge, propagator) of each step of the march from the tip: single segments,
        or with few sweep points the products of the segments between two stops (edges
        with an absorber or a load, factorisations)."""
        nseg = self.segments.count
        if n >= self.GROUP_BELOW:
            return [(s, props[:, s]) for s in range(nseg - 1, -1, -1)]
        _, groups, idx = self._groups(load_edges)
        G = self._products(props, idx)
        return [(b, G[:, g]) for g, (b, _) in enumerate(groups)]

    def states(self, march: March, w: np.ndarray) -> np.ndarray:
        """
        States z (n, n_edges, 10) at every edge (root first), physical units.

        For final coordinates ``w`` (n, k) -- a mode -- or (n, k, c) with the load cases'
        particular parts (one state per case: (n, n_edges, 10, c)); back-substitution through the
        factorisations of a recorded march.  A march by groups records its stops only: the
        edges inside a group follow from the state at its tip side, segment by segment
        (nothing acts between two stops), so that recording costs the groups' march.
        """
        D = self.segments.scale
        cases = w.ndim == 3
        cur = w if cases else w[..., None]
        nedge = self.edges.size
        out = np.zeros((w.shape[0], nedge, 10, cur.shape[2]), dtype=complex)
        inner, sv = [], None
        for rec in reversed(march.records):
            if rec[0] == "qr":
                _, R, coeff = rec
                a0 = R.shape[1]
                x = cur[:, :a0, :] - (coeff if cases else 0.0)
                cur = np.linalg.solve(R, x)
            elif rec[0] == "inner":
                inner.append(rec[1:])
            elif rec[0] == "points":
                sv = rec[1]
            else:
                _, e, a0, Y, Pst = rec
                z = Y @ cur[:, :a0, :]
                if cases:
                    z = z + Pst
                out[:, e] = z
        if inner:
            # a group of a grouped march was recorded at its ends only: its inner edges
            # from the state at its tip side, segment by segment (nothing acts between)
            T = self.segments.propagators(sv)
            for b, end in inner:
                for e in range(end - 1, b, -1):
                    out[:, e] = T[:, e] @ out[:, e + 1]
        out *= D[None, None, :, None]
        return out if cases else out[..., 0]

    def determinant(self, omega: complex | np.ndarray) -> np.ndarray:
        """
        Return the pole-free frequency function det M (complex, bounded by one).

        The frequency determinant divided by a positive function (module docstring).

        The last factorisation, at the root, is not made: with the stack S there, the
        march's M is M_S R^-1 (M_S: the same rows of S, S = Q R), so det M = det M_S /
        det R, and det R = sqrt(det S^H S) (diag R > 0): the same function for a Gram
        determinant instead of a QR per frequency.  Its rounding (the Gram matrix squares
        S's condition number, at most MAX_GROWTH_BETWEEN_QR since the last factorisation)
        scales the function by a positive factor 1 + O(1e-10) and moves no root.  Taken in
        chunks of ``march_chunk`` points, so that the march's matrices of thousands of
        frequencies are never held at once (k x k each: 133 unknowns, 0.28 MB a point).
        """
        om = np.asarray(omega)
        flat = np.atleast_1d(om).ravel()
        chunk = self.march_chunk()
        out = np.empty(flat.shape, dtype=complex)
        for i in range(0, flat.size, chunk):
            m = self.march(flat[i: i + chunk], _final_qr=False)
            S = np.concatenate(
                [m.M, m.root / self.segments.scale[None, 5:, None], m.angles], axis=1
            )
            gram = np.swapaxes(S.conj(), 1, 2) @ S  # (a batched product: einsum is 10x slower)
            dg = np.linalg.det(gram).real
            lost = ~(dg > 0.0)  # S too ill-conditioned for its square (a 10 m mass offset)
            if np.any(lost):  # det R of a QR there: never NaN
                r = np.linalg.qr(S[lost], mode="r")
                dg[lost] = np.abs(np.prod(np.diagonal(r, axis1=-2, axis2=-1), axis=-1)) ** 2
            out[i: i + chunk] = np.linalg.det(m.M) / np.sqrt(dg)
        return out.reshape(np.shape(om)) if om.ndim else out

    def solve(self, values: np.ndarray, cases: Sequence[LoadCase]) -> tuple:
        """
        Return the unknowns u = (z_f(0), angles) for each load case: (n, k, c).

        In chunks of ``march_chunk`` points (the march's matrices are not held for all at
        once).
        """
        v = np.atleast_1d(np.asarray(values))
        chunk = self.march_chunk(len(cases))
        parts = []
        for i in range(0, v.size, chunk):
            m = self.march(v[i: i + chunk], cases)
            parts.append(m.unknowns(np.linalg.solve(m.M, m.rhs)))
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def sweep_matrices(self, speeds: np.ndarray, cases: Sequence[LoadCase]) -> np.ndarray:
        """
        Return the march's final arrays over rotor ``speeds``, smooth in Omega.

        A model built with ``excitation``; one (n, k + 5 + p, k + c) array [[M, rhs], [root,
        root_p], [angles, angles_p]], smooth in Omega (the factorisations are unique with a
        positive diagonal): what ``Estimator.sweep`` interpolates.
        """
        if self.excitation is None:
            raise ConfigError(
                "excitation", None, "sweep_matrices needs a model swept over rotor speed"
            )
        m = self.march(np.atleast_1d(np.asarray(speeds, dtype=float)), cases)
        return np.concatenate(
            [
                np.concatenate([m.M, m.rhs], axis=2),
                np.concatenate([m.root, m.root_p], axis=2),
                np.concatenate([m.angles, m.angles_p], axis=2),
            ],
            axis=1,
        )

    @staticmethod
    def unpack_sweep(A: np.ndarray, k: int) -> tuple:
        """Split :meth:`sweep_matrices` rows back into (M, rhs, root, root_p, angles, angles_p)."""
        return (
            A[:, :k, :k],
            A[:, :k, k:],
            A[:, k: k + 5, :k],
            A[:, k: k + 5, k:],
            A[:, k + 5:, :k],
            A[:, k + 5:, k:],
        )

    def paper_determinant(self, omega: complex | np.ndarray) -> np.ndarray:
        """
        Return the paper's frequency determinant det T_ff(R) with [T] = T2 [P] T1 (eqs. 20-22).

        From the root: poles at the uncoupled pendulum frequencies (Fig. 4) and the plain
        transfer's loss of digits; for plots and checks only.
        """
        sv, om, Wv = self.points(omega)
        back = self.segments.propagators(sv, balanced=False)
        T = np.broadcast_to(np.eye(10, dtype=complex), (om.size, 10, 10)).copy()
        pms = {j: a.point_matrix(om, Wv) for j, a in enumerate(self.absorbers)}
        for j in self._edge_index.get(0, ()):
            T = pms[j] @ T
        for s in range(self.segments.count):
            T = np.linalg.solve(back[:, s], T)
            for j in self._edge_index.get(s + 1, ()):
                T = pms[j] @ T
        return np.linalg.det(T[:, 5:, 5:])


def _orthonormalise(S, P, a):
    """S[:, :, :a] = Q R in place (Householder; diag R real and positive, so Q is unique
    and continuous in the sweep value); the particular columns P lose their projection on
    span(Q).  Returns (R, Q^H P): the new coordinates are R w + Q^H P."""
    Q, R = np.linalg.qr(S[:, :, :a])
    d = np.diagonal(R, axis1=1, axis2=2)
    mag = np.abs(d)
    ph = np.where(mag > 0, d / np.where(mag > 0, mag, 1.0), 1.0)
    S[:, :, :a] = Q * ph[:, None, :]
    R *= np.conj(ph)[:, :, None]
    if P.shape[2] == 0:  # no load case (a frequency function): nothing to project
        return R, P[:, :a, :]
    Q = S[:, :, :a]
    coeff = np.conj(np.swapaxes(Q, 1, 2)) @ P
    P -= Q @ coeff
    return R, coeff
