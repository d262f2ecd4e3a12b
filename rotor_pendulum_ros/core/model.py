"""The blade-plus-absorbers system at one rotor speed: transfer along the span.

Product rule of eq. (20): the span is cut at every table station, absorber and load
station into Magnus segments (``field.FieldSegments``); point relations act between
them.  Instead of forming [P] (singular at the pendulum frequencies) the pendulum angles
are carried as extra unknowns: with u = (z_f(0), theta_1, ..., theta_k) the state is
z(x) = Z(x) u (+ a particular part for loads), and the clamped-free problem is the
square "augmented" system

    [ z_f(R) ; pendulum equations ] = Aug(omega) u (+ c) = 0.

det Aug = det T_ff * a1 a2 ... up to constants, i.e. the paper's frequency determinant
(eq. 21/22) with its poles at omega_p1, omega_p2 (Fig. 4) removed.
"""
from __future__ import annotations

import math

import numpy as np

from .absorbers import AbsorberAtStation
from .errors import ConfigError
from .field import FieldSegments, local_wavenumber
from .loads import LoadCase

#: Magnus-6 step in units of the local wavenumber.  On the paper's cases 0.35 gives
#: 6e-10 and 0.8 about 2e-7 relative frequency error below 450 rad/s (sixth order:
#: halving the step divides the error by ~64); 0.8 keeps a margin of five to the 1e-6
#: target (test_convergence).
STEP_PER_WAVENUMBER = 0.8
MIN_SEGMENTS_PER_PIECE = 2
#: Largest root-to-tip growth (decimal digits, ``BladeSystem.growth_digits``) at which the
#: clamped-free solve still keeps about two significant digits of the root forces (1e-4
#: relative at 12 digits, 1e-2 at 14 on the paper's blade).
MAX_GROWTH_DIGITS = 14.0


class BladeSystem:
    """Blade and absorbers, ready to be swept over frequency or over rotor speed.

    Args:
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
    """

    def __init__(self, blade, absorbers=(), rotor_speed=0.0, max_frequency=500.0,
                 extra_stations=(), refinement=1.0, excitation=None):
        if isinstance(rotor_speed, bool) or not isinstance(rotor_speed, (int, float, np.floating)) \
                or not math.isfinite(rotor_speed):
            raise ConfigError("rotor_speed", rotor_speed, "must be a finite number")
        if rotor_speed < 0.0:
            raise ConfigError("rotor_speed", rotor_speed, "must be >= 0 rad/s")
        if not (math.isfinite(max_frequency) and max_frequency > 0.0):
            raise ConfigError("max_frequency", max_frequency, "must be > 0 rad/s")
        self.blade = blade
        self.rotor_speed = float(rotor_speed)
        self.excitation = None if excitation is None else (float(excitation[0]), float(excitation[1]))
        if self.excitation is not None:
            a, b = self.excitation
            max_frequency = max(float(max_frequency), math.sqrt(max(a + b * self.rotor_speed ** 2, 0.0)))
        self.max_frequency = float(max_frequency)
        absorbers = list(absorbers)
        names = [a.name for a in absorbers]
        if len(set(names)) != len(names):
            raise ConfigError("absorbers.names", names, "absorber names must be unique")
        self.absorbers = [AbsorberAtStation(a, blade, self.rotor_speed) for a in absorbers]
        # unknown layout: 5 root forces, then the angles of each absorber
        self.angle_columns = []
        col = 5
        for a in self.absorbers:
            self.angle_columns.append(list(range(col, col + a.n_angles)))
            col += a.n_angles
        self.n_unknowns = col
        for s in extra_stations:
            if not (0.0 <= s <= blade.span):
                raise ConfigError("load.station", s, f"must lie on the blade, 0 <= x <= {blade.span} m")
        cuts = set(blade.breakpoints.tolist()) | {a.station for a in self.absorbers} \
            | {float(s) for s in extra_stations}
        cuts = np.array(sorted(cuts))
        self._build_segments(cuts, refinement)

    # -- construction -------------------------------------------------------------
    def tension_per_omega2(self, x):
        """T(x)/Omega^2 [kg m]: eq. (18) plus eq. (19) for the absorbers outboard."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        tau = self.blade.centrifugal_integral(x)
        for a in self.absorbers:
            tau = tau + np.where(x < a.station, a.mass * a.x0, 0.0)
        return tau

    def tension(self, x, rotor_speed=None):
        """Centrifugal tension T(x) [N] at ``rotor_speed`` (default: the model's)."""
        W = self.rotor_speed if rotor_speed is None else rotor_speed
        return W * W * self.tension_per_omega2(x)

    def growth_digits(self, rotor_speed, omega, n=400):
        """log10 of the growth of the fastest evanescent solution from root to tip,
        exp(int_0^R k_e dx), with k_e^2 = T/2EI + sqrt((T/2EI)^2 + m omega^2/EI) the decay
        rate of a locally uniform tensioned beam (EI the smaller bending stiffness).

        The clamped-free solve recovers the root forces from tip conditions that mix this
        solution with the decaying ones, so round-off is amplified by about this factor:
        on the paper's blade the solution is good to 1e-4 at 12 digits, 1e-2 at 14 and 1e-1 at
        16 (twice-refined models compared), hence :data:`MAX_GROWTH_DIGITS`.
        """
        cache = getattr(self, "_growth_tables", None)
        if cache is None or cache[0] != n:
            b = self.blade
            x = np.linspace(0.0, b.span, n)
            ei = np.minimum(b.value("ei_flap", x), b.value("ei_chord", x))
            cache = (n, x, np.abs(self.tension_per_omega2(x)) / (2.0 * ei), b.value("mass", x) / ei)
            self._growth_tables = cache
        _, x, tau, m_ei = cache
        t2 = float(rotor_speed) ** 2 * tau
        ke = np.sqrt(t2 + np.sqrt(t2 * t2 + m_ei * float(omega) ** 2))
        return float(np.sum(0.5 * (ke[1:] + ke[:-1]) * np.diff(x))) / math.log(10.0)

    def _build_segments(self, cuts, refinement):
        blade = self.blade
        edges = [cuts[0]]
        interval = []
        kappa_max = 1.0 / blade.span
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b - a <= 1e-12 * blade.span:
                continue
            k = int(blade.interval_index(0.5 * (a + b)))
            # graded: edges at equal increments of int kappa dx (tension falls outboard)
            probe = np.linspace(a, b, 17)
            kap = local_wavenumber(blade, probe, np.full(probe.size, k), self.rotor_speed,
                                   self.tension(probe), self.max_frequency, reduce=False)
            kappa_max = max(kappa_max, float(kap.max()))
            cum = np.concatenate([[0.0], np.cumsum(0.5 * (kap[1:] + kap[:-1]) * np.diff(probe))])
            n = max(MIN_SEGMENTS_PER_PIECE, int(math.ceil(cum[-1] / STEP_PER_WAVENUMBER)))
            n = int(math.ceil(n * refinement))
            inner = np.interp(np.linspace(0.0, cum[-1], n + 1)[1:-1], cum, probe)
            edges.extend(inner.tolist() + [b])
            interval.extend([k] * n)
        self.edges = np.array(edges)
        if self.excitation is None:
            self.line = (self.rotor_speed ** 2, 0.0, 0.0, 1.0)
        else:
            self.line = (0.0, self.excitation[0], 1.0, self.excitation[1])
        s_ref = self.max_frequency ** 2 if self.excitation is None else self.rotor_speed ** 2
        self.segments = FieldSegments(blade, self.edges, np.array(interval), self.tension_per_omega2,
                                      self.line, kappa=kappa_max, s_ref=max(s_ref, 1e-12),
                                      s_range=(0.0, max(s_ref, 1e-12)))
        # which absorbers act at which edge
        self._edge_index = {}
        for j, a in enumerate(self.absorbers):
            e = int(np.argmin(np.abs(self.edges - a.station)))
            self._edge_index.setdefault(e, []).append(j)

    def points(self, values):
        """(s, omega, Omega) of sweep values: frequencies, or rotor speeds with an excitation."""
        v = np.atleast_1d(np.asarray(values))
        if self.excitation is None:
            om = v.astype(complex)
            return om * om, om, np.full(om.shape, self.rotor_speed)
        W = v.astype(float)
        a, b = self.excitation
        om = np.sqrt(np.maximum(a + b * W * W, 0.0)).astype(complex)
        return W * W, om, W

    def edge_of(self, station, exact=False):
        """Index of the segment edge at ``station`` (nearest; ``exact`` demands a cut)."""
        e = int(np.argmin(np.abs(self.edges - station)))
        if exact and abs(self.edges[e] - station) > 1e-9 * self.blade.span:
            raise ConfigError("load.station", station,
                              "is not a cut of this model: build it with extra_stations=[...]")
        return e

    def _distributed_terms(self, sv, distributed):
        """Particular part of eq. (24) over each segment: h sum_i w_i Phi(b, s_i) f(s_i).

        Three Gauss-Legendre nodes s_i per segment (sixth order, like the Magnus step);
        Phi(b, s_i) is the Magnus propagator from the node to the segment end.
        Returns (n_omega, nseg, 10) or None.
        """
        if not distributed:
            return None
        seg = self.segments
        nodes = seg.nodes                                          # (nseg, 3)
        f = np.zeros((seg.count, 3, 10), dtype=complex)
        for d in distributed:
            f += d.density(nodes.ravel()).reshape(seg.count, 3, 10)
        active = np.where(np.any(f != 0, axis=(1, 2)))[0]
        out = np.zeros((sv.size, seg.count, 10), dtype=complex)
        if active.size == 0:
            return out
        key = (tuple(id(d) for d in distributed),)
        cache = getattr(self, "_dist_cache", None)
        if cache is None or cache[0] != key:
            starts = nodes[active].ravel()
            ends = np.repeat(self.edges[1:][active], 3)
            sub = FieldSegments(self.blade, None, np.repeat(seg.interval[active], 3),
                                self.tension_per_omega2, self.line, kappa=seg.kappa,
                                starts=starts, ends=ends, scale=seg.scale, s_range=seg.s_range)
            self._dist_cache = cache = (key, sub, distributed)
        sub = cache[1]
        phi = sub.propagators(sv).reshape(sv.size, active.size, 3, 10, 10)
        w = np.array([5.0, 8.0, 5.0]) / 18.0
        contrib = np.einsum("nsiab,sib,i->nsa", phi, f[active], w)
        out[:, active] = contrib * seg.h[active][None, :, None]
        return out

    # -- sweeping ------------------------------------------------------------------
    def transfer(self, omega, loads=(), record=False):
        """Carry the unknowns from root to tip at every frequency.

        ``loads`` is a :class:`~rotor_pendulum_ros.core.loads.LoadCase` or an iterable of
        point loads.  Returns (aug, rhs, states): ``aug`` (n, k, k), ``rhs`` (n, k) for
        the loads (zeros without loads), and, if ``record``, the state matrices at every
        edge (n, n_edges, 10, k+1) whose last column is the particular (load) part.
        """
        case = loads if isinstance(loads, LoadCase) else LoadCase(point=list(loads))
        aug, rhs, rec = self.transfer_cases(omega, [case], record)
        return aug, rhs[..., 0], rec

    def transfer_cases(self, omega, cases, record=False):
        """As :meth:`transfer` for several load cases at once: one particular column per
        case, so ``rhs`` is (n, k, n_cases) and the states (n, n_edges, 10, k+n_cases)."""
        sv, om, Wv = self.points(omega)
        n = om.size
        k = self.n_unknowns
        p = len(cases)
        ncol = k + p
        Z = np.zeros((n, 10, ncol), dtype=complex)
        Z[:, 5:, :5] = np.eye(5)
        rows = np.zeros((n, k - 5, ncol), dtype=complex)
        load_at = {}
        for c, case in enumerate(cases):
            for ld in case.point:
                load_at.setdefault(self.edge_of(ld.station, exact=True), []).append((k + c, ld.vector()))
        blocks = [a.blocks(om, Wv) for a in self.absorbers]
        props = self.segments.propagators(sv)
        dist = [(k + c, self._distributed_terms(sv, case.distributed))
                for c, case in enumerate(cases) if case.distributed]
        rec = np.empty((n, self.edges.size, 10, ncol), dtype=complex) if record else None

        def point_events(e):
            for j in self._edge_index.get(e, ()):
                Bz, Bt, Ez, Et = blocks[j]
                cols = self.angle_columns[j]
                r0 = cols[0] - 5 if cols else 0
                if cols:
                    rows[:, r0:r0 + len(cols), :] = Ez @ Z[:, :5, :]
                    rows[:, r0:r0 + len(cols), cols] += Et
                Z[:, 5:, :] += Bz @ Z[:, :5, :]
                if cols:
                    Z[:, 5:, cols] += Bt
            for col, f in load_at.get(e, ()):
                Z[:, :, col] += f

        # a point event at the root edge acts on the root state (before any segment)
        point_events(0)
        if record:
            rec[:, 0] = Z
        events = set(self._edge_index) | set(load_at)
        for s in range(self.segments.count):
            Z = props[:, s] @ Z
            for col, d in dist:
                Z[:, :, col] += d[:, s]
            if s + 1 in events:
                point_events(s + 1)
            if record:
                rec[:, s + 1] = Z
        aug = np.concatenate([Z[:, 5:, :k], rows[:, :, :k]], axis=1)
        rhs = -np.concatenate([Z[:, 5:, k:], rows[:, :, k:]], axis=1)
        return aug, rhs, rec

    def sweep_matrices(self, speeds, cases):
        """[aug | rhs] of :meth:`transfer_cases` over rotor ``speeds`` (a model built with
        ``excitation``), as one (n, k, k + n_cases) array that is an entire function of
        Omega: the pendulum rows, which ``AbsorberAtStation.blocks`` divides by
        l max(Omega^2, |omega^2|) (not smooth in Omega), are divided instead by
        l ((1 + b) Omega^2 + a), a polynomial that vanishes only where every term of the
        row does (a = 0, Omega = 0).  Scaling a row does not change the solution."""
        if self.excitation is None:
            raise ConfigError("excitation", None, "sweep_matrices needs a model swept over rotor speed")
        W = np.atleast_1d(np.asarray(speeds, dtype=float))
        aug, rhs, _ = self.transfer_cases(W, cases)
        out = np.concatenate([aug, rhs], axis=2)
        if self.n_unknowns > 5:
            a, b = self.excitation
            W2 = W * W
            w2 = np.maximum(a + b * W2, 0.0)
            num = np.maximum(W2, w2).clip(min=1e-300)
            den = ((1.0 + b) * W2 + a)
            fac = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 1.0)
            out[:, 5:] *= fac[:, None, None]
        return out

    def determinant(self, omega):
        """Pole-free frequency function det Aug(omega) (complex)."""
        aug, _, _ = self.transfer_cases(omega, [LoadCase()])
        return np.linalg.det(aug)

    def paper_determinant(self, omega):
        """The paper's frequency determinant det T_ff(R) with [T] = T2 [P] T1 (eqs. 20-22).

        Has poles at the uncoupled pendulum frequencies (Fig. 4); for plots and checks
        only -- roots are searched on :meth:`determinant`.
        """
        sv, om, Wv = self.points(omega)
        props = self.segments.propagators(sv)
        T = np.broadcast_to(np.eye(10, dtype=complex), (om.size, 10, 10)).copy()
        pms = {j: a.point_matrix(om, Wv) for j, a in enumerate(self.absorbers)}
        for j in self._edge_index.get(0, ()):
            T = pms[j] @ T
        for s in range(self.segments.count):
            T = props[:, s] @ T
            for j in self._edge_index.get(s + 1, ()):
                T = pms[j] @ T
        return np.linalg.det(T[:, 5:, 5:])
