"""What the estimator publishes, as plain values: one source for the node (which fills
rclpy messages, ``ros.messages``) and replay (which encodes CDR, ``io.cdr``).

What the values on each topic mean (SI units, REP-103); the topics, types and QoS are
``contract.ROLES``:

``root_loads/real``, ``root_loads/imag`` (geometry_msgs/WrenchStamped): torque.x = m_x,
    torque.y = m_y, torque.z = m_z [N m], force.y = v_y, force.z = v_z [N], force.x = 0;
    the paper's sign convention (Table 2).
``pendulum_deflection/real``, ``/imag`` (sensor_msgs/JointState): names
    ``<absorber>/theta1``, ``<absorber>/theta2``, positions [rad] (a simple pendulum's theta1
    is 0: its rod is locked in-plane).
``natural_frequencies`` (sensor_msgs/JointState): one entry per mode below
    ``max_frequency``, sorted: name ``mode<k>_<F|C|T>`` with ``_PM`` for a pendulum mode,
    velocity = natural frequency [rad/s], position = frequency per rev omega/Omega (0 at rest
    and where the ratio would overflow: no NaN or Inf is ever published),
    effort = damping ratio zeta = Im omega / |omega| (positive: the mode decays).
``root_loads/order_<k>/real|imag``, ``pendulum_deflection/order_<k>/real|imag``: the same
    for each further blade order k of ``harmonic_orders`` (loads on
    ``harmonic_load/order_<k>``); the plain topics are the principal order
    ``excitation.harmonic``.
``hub_loads/real``, ``hub_loads/imag`` (geometry_msgs/WrenchStamped, frame ``hub_frame_id``,
    default ``hub``): the fixed-frame hub loads of ``rotor.blades`` blades at the lowest
    fixed-frame order p N_b that the served blade orders reach (N_b/rev for the orders N_b
    - 1, N_b, N_b + 1); each higher reached order on ``hub_loads/order_<n>/real|imag``.
    force [N], torque [N m], the complex C of Re(C e^{i n psi}) in the hub frame (x aft,
    y starboard, z up; psi = Omega t, the azimuth of the blade whose loads are given,
    from aft, counter-clockwise from above; ``core.hub``).  Published only when some
    order reaches the hub.
``/diagnostics`` (diagnostic_msgs/DiagnosticArray): ``<node>: inputs`` and ``<node>:
    estimate`` statuses; levels 0 OK, 1 WARN, 2 ERROR; values as text (floats to 6 digits).
"""

from __future__ import annotations

import numpy as np

from .core.response import ROOT_LOADS

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def root_load_parts(root, part):
    """(force, torque), each (n, 3), of root loads ``root`` {name: complex array or scalar};
    ``part`` is numpy.real or numpy.imag."""
    r = {k: np.atleast_1d(part(np.asarray(root[k]))) for k in ROOT_LOADS}
    zero = np.zeros_like(r["v_y"], dtype=float)
    force = np.stack([zero, r["v_y"], r["v_z"]], axis=1).astype(float)
    torque = np.stack([r["m_x"], r["m_y"], r["m_z"]], axis=1).astype(float)
    return force, torque


def load_parts(load, part):
    """(force, torque), each (1, 3), of a load {q, l_y, l_z: complex} in the harmonic_load
    mapping (force.y = l_y, force.z = l_z, torque.x = q; a component left out is 0)."""
    q, ly, lz = (float(part(load.get(k, 0j))) for k in ("q", "l_y", "l_z"))
    return np.array([[0.0, ly, lz]]), np.array([[q, 0.0, 0.0]])


def hub_parts(harmonic, part):
    """(force, torque), each (n, 3), of a ``core.hub.HubHarmonic`` (its force and moment
    (3,) or (3, n)); ``part`` is numpy.real or numpy.imag."""
    f = np.asarray(part(harmonic.force), dtype=float).reshape(3, -1).T
    t = np.asarray(part(harmonic.moment), dtype=float).reshape(3, -1).T
    return f, t


def deflection_names(angles):
    """JointState names of the pendulum angles {absorber: {angle: value}}."""
    return [f"{a}/{nm}" for a in angles for nm in ("theta1", "theta2")]


def deflection_parts(angles, part):
    """(n, len(names)) positions [rad] of the pendulum angles in ``deflection_names`` order."""
    cols = [
        np.atleast_1d(part(np.asarray(d.get(nm, 0j), dtype=complex)))
        for d in angles.values()
        for nm in ("theta1", "theta2")
    ]
    if not cols:
        return np.zeros((0, 0))
    n = max(c.size for c in cols)
    return np.stack([np.broadcast_to(c, (n,)) for c in cols], axis=1).astype(float)


def mode_fields(modal):
    """(names, positions per rev, velocities rad/s, efforts = damping ratios) of a modal
    result's natural frequencies."""
    W = modal.rotor_speed
    names, pos, vel, eff = [], [], [], []
    for k, m in enumerate(modal.modes, 1):
        names.append(f"mode{k}_{m.label}{'_PM' if m.pendulum_mode else ''}")
        vel.append(float(m.frequency))
        per_rev = float(m.frequency / W) if W > 0 else 0.0
        pos.append(per_rev if np.isfinite(per_rev) else 0.0)  # 0 at rest (and next to it)
        eff.append(float(m.damping_ratio))
    return names, pos, vel, eff


def status(name, level, message, values, hardware_id):
    """One diagnostic status as a dict (level int, name, message, hardware_id, values text)."""
    return {
        "level": int(level),
        "name": str(name),
        "message": str(message),
        "hardware_id": str(hardware_id),
        "values": {
            str(k): (f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in values.items()
        },
    }
