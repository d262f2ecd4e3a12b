"""Forced harmonic response (eqs. 23-29): root forces and pendulum deflections.

For harmonic loads at frequency omega the amplitudes obey z' = A z + f (eq. 23).  With
the clamped root (z_d(0) = 0) and free tip (z_f(R) = 0) the unknowns are z_f(0) and the
pendulum angle amplitudes; ``BladeSystem.transfer`` carries them with the particular
(load) part along the span, and one square solve per frequency gives them all (the
direct transmission-matrix method of eqs. 26-28, with the angles kept as unknowns).

The excitation exactly at an uncoupled pendulum frequency needs no special case: there
the angle's equation loses its own term (a1 = 0 or a2 = 0) and becomes the constraint of
eq. (29) on the blade motion at the hinge (in general the vanishing of the numerator of
eq. 9a; v_A = z_A phi_A at omega_p1 only without offsets and Theta01 = 0), while the angle
amplitude is the unknown reaction.  The solution is continuous through omega_p.

Sign convention of the results: the paper's Table 2 -- the state holds -v_y, -v_z; the
results give m_x, m_z, m_y, v_y, v_z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from .errors import ConfigError, SolverError
from .loads import LoadCase
from .model import BladeSystem

ROOT_LOADS = ("m_x", "m_z", "m_y", "v_y", "v_z")
#: |a_j| below this fraction of Omega^2 l counts as "at the pendulum frequency".
CONSTRAINED_TOL = 1e-9


@dataclass
class FrequencyResponse:
    """
    Response at one or more excitation frequencies (arrays over frequencies).

    root_loads: name -> complex array [N m for m_*, N for v_*], paper sign convention;
    pendulum_angles: absorber -> {'theta1': complex array, 'theta2': ...} [rad];
    constrained: bool array, True where omega is at an uncoupled pendulum frequency;
    x, states: stations [m] and complex states (n_omega, n_x, 10) if requested.
    """

    rotor_speed: float
    frequencies: np.ndarray
    root_loads: dict
    pendulum_angles: dict
    constrained: np.ndarray
    x: np.ndarray | None = None
    states: np.ndarray | None = field(default=None, repr=False)
    rotor_speeds: np.ndarray | None = None
    nearest_mode: list | None = None  # per frequency: {frequency_rad_s, label, margin, near}

    def root_vector(self) -> np.ndarray:
        """(n_omega, 5) complex array in the order m_x, m_z, m_y, v_y, v_z."""
        return np.stack([self.root_loads[k] for k in ROOT_LOADS], axis=1)

    def at(self, i: int) -> dict:
        """Return the i-th frequency as plain Python values (for messages and JSON)."""
        return {
            "frequency_rad_s": float(self.frequencies[i]),
            "root_loads": {k: complex(v[i]) for k, v in self.root_loads.items()},
            "pendulum_angles": {
                a: {n: complex(v[i]) for n, v in d.items()}
                for a, d in self.pendulum_angles.items()
            },
            "constrained": bool(self.constrained[i]),
            "nearest_mode": None if self.nearest_mode is None else dict(self.nearest_mode[i]),
        }

    def resonant(self) -> list:
        """Return the indices of the frequencies near a natural frequency (the margin's)."""
        return [i for i, n in enumerate(self.nearest_mode or ()) if n and n["near"]]


def root_loads_of(u):
    """The root loads in the paper's sign convention (Table 2) from the unknowns of the
    solution, whose first five are z_f(0) = (m_x, m_z, m_y, -v_y, -v_z)."""
    return {
        "m_x": u[..., 0],
        "m_z": u[..., 1],
        "m_y": u[..., 2],
        "v_y": -u[..., 3],
        "v_z": -u[..., 4],
    }


def constrained_at(absorbers, om, Wv):
    """True where the excitation ``om`` is at an uncoupled pendulum frequency of one of the
    placed ``absorbers`` at rotor speeds ``Wv`` (a_1 or a_2 of eq. 9 below CONSTRAINED_TOL
    of Omega^2 l): the constrained case of eq. (29); never with hinge damping."""
    constrained = np.zeros(np.shape(om), dtype=bool)
    for a in absorbers:
        if a.kind == "mass" or a.absorber.hinge_damping > 0.0:
            continue  # a damped hinge keeps the pendulum equation regular at omega_p
        scale = np.maximum(Wv**2 * a.length, 1e-300)
        for den in a.angle_denominators(om, Wv):
            constrained |= np.abs(den) <= CONSTRAINED_TOL * scale
    return constrained


def _check_frequencies(omega):
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    if om.size == 0:
        raise ConfigError("frequency", [], "needs at least one excitation frequency")
    bad = ~np.isfinite(om) | (om <= 0.0)
    if np.any(bad):
        raise ConfigError("frequency", float(om[bad][0]), "must be a finite number > 0 rad/s")
    return om


def forced_response(
    system: BladeSystem,
    loads: LoadCase,
    omega: float | np.ndarray,
    along_span: bool = False,
) -> FrequencyResponse:
    """
    Root forces and pendulum angles for ``loads`` at frequencies ``omega`` [rad/s].

    Vectorised over frequencies (one batched transfer and one batched solve).  For a
    system built with an ``excitation`` the values are rotor speeds instead, each with
    its own excitation frequency (``FrequencyResponse.rotor_speeds``).
    """
    if system.excitation is None:
        om = _check_frequencies(omega)
        Wv = np.full(om.size, system.rotor_speed)
    else:
        _, omc, Wv = system.points(omega)
        om = _check_frequencies(omc.real)
    if not isinstance(loads, LoadCase):
        loads = LoadCase(point=list(loads))
    if loads.empty:
        raise ConfigError("loads.names", [], "the response needs at least one load")
    march = system.march(om if system.excitation is None else Wv, [loads], record=along_span)
    if not (np.all(np.isfinite(march.M)) and np.all(np.isfinite(march.rhs))):
        raise SolverError("the march produced non-finite numbers")
    try:
        w = np.linalg.solve(march.M, march.rhs)
        u = march.unknowns(w)[..., 0]
    except np.linalg.LinAlgError:
        # exactly at a natural frequency the undamped response is unbounded
        raise SolverError(
            "the excitation frequency is a natural frequency of the blade: "
            "the undamped response is unbounded"
        ) from None
    if not np.all(np.isfinite(u)):
        raise SolverError("the excitation frequency is a natural frequency of the blade")
    root = root_loads_of(u)
    angles = {
        a.name: {n: u[:, c] for n, c in zip(a.absorber.angles, system.angle_columns[j])}
        for j, a in enumerate(system.absorbers)
    }
    constrained = constrained_at(system.absorbers, om, Wv)
    x = states = None
    if along_span:
        states = system.states(march, w)[..., 0]
        x = system.edges.copy()
    return FrequencyResponse(
        rotor_speed=float(Wv[0]),
        frequencies=om,
        root_loads=root,
        pendulum_angles=angles,
        constrained=constrained,
        x=x,
        states=states,
        rotor_speeds=Wv,
    )


def response_for(config, omega=None, rotor_speed=None, along_span=False, resonance_margin=None):
    """Response of a config's load case (default frequency: its excitation), each result
    with its ``nearest_mode``: the natural frequency nearest to it (from a modal analysis
    of the same system up to 1.05 times the highest excitation), its label, the relative
    margin |omega - f| / f, and ``near`` when that is within ``resonance_margin``
    (default: the node parameter's default), the rule of the node's diagnostics."""
    from . import system_for
    from .modes import modal_analysis
    from .settings import Settings

    W = config.rotor_speed if rotor_speed is None else rotor_speed
    if omega is None:
        omega = config.excitation_frequency(W)
    om = _check_frequencies(omega)
    top = max(config.max_frequency, float(np.max(om)) * 1.05)
    system = system_for(config, W, top)
    res = forced_response(system, config.loads, om, along_span=along_span)
    margin = (
        Settings.resonance_margin
        if resonance_margin is None
        else float(resonance_margin)
    )
    return with_nearest_modes(res, modal_analysis(system, top), margin)


def response_by_order(config, rotor_speed=None, along_span=False, resonance_margin=None):
    """[(order, FrequencyResponse)]: the response to the loads of each harmonic order
    (``loads.<name>.harmonic``, default ``excitation.harmonic``) at omega = order x Omega,
    superposed in time; with a fixed excitation frequency one result, order None."""
    import dataclasses

    W = config.rotor_speed if rotor_speed is None else rotor_speed
    if config.frequency > 0.0:
        return [(None, response_for(config, None, W, along_span, resonance_margin))]
    if W <= 0.0:
        raise ConfigError("rotor_speed", W, "a harmonic excitation needs a rotor speed > 0")
    out = []
    for p in config.loads.orders(config.harmonic):
        sub = dataclasses.replace(config, loads=config.loads.of_order(p, config.harmonic))
        out.append((p, response_for(sub, [p * W], W, along_span, resonance_margin)))
    return out


def with_nearest_modes(res, modal, margin):
    """``res`` with ``nearest_mode`` filled from ``modal`` (see :func:`response_for`)."""
    from .modes import nearest_modes

    if not modal.modes:
        res.nearest_mode = [None] * res.frequencies.size
        return res
    k, rel, near = nearest_modes(modal, res.frequencies, margin)
    res.nearest_mode = []
    for ki, r, n in zip(k, rel, near):
        m = modal.modes[int(ki)]
        res.nearest_mode.append(
            {
                "frequency_rad_s": float(m.frequency),
                "mode": int(ki) + 1,
                "label": m.label + ("_PM" if m.pendulum_mode else ""),
                "margin": float(r),
                "near": bool(n),
            }
        )
    return res
