"""ROS messages <-> core values (no numerics here).

Topic contract (SI units, REP-103):

``rotor_speed`` (sensor_msgs/JointState, in): Omega [rad/s] is ``velocity[i]`` of the joint
    named by parameter ``rotor_joint``; ``name`` and ``velocity`` must have matching lengths.
``harmonic_load`` (geometry_msgs/WrenchStamped, in): in-phase parts of the concentrated
    harmonic load at ``harmonic_load_station``: force.y = l_y [N], force.z = l_z [N],
    torque.x = q [N m]; ``harmonic_load/quadrature`` the out-of-phase parts (the load is
    Re[(in-phase + i quadrature) e^{i omega t}]).
``root_loads/real``, ``root_loads/imag`` (geometry_msgs/WrenchStamped, out): in frame
    ``frame_id``: torque.x = m_x, torque.y = m_y, torque.z = m_z [N m], force.y = v_y,
    force.z = v_z [N], force.x = 0; the paper's sign convention (Table 2).
``pendulum_deflection/real``, ``/imag`` (sensor_msgs/JointState, out): names
    ``<absorber>/theta1``, ``<absorber>/theta2``, positions [rad] (a simple pendulum's
    theta1 is 0: its rod is locked in-plane).
``natural_frequencies`` (sensor_msgs/JointState, out, transient local): one entry per
    mode below ``max_frequency``, sorted: ``name`` = ``mode<k>_<F|C|T>`` with ``_PM``
    appended for a pendulum mode, ``velocity`` = natural frequency [rad/s],
    ``position`` = frequency per rev omega/Omega (0 at rest), ``effort`` empty; the
    header stamp is that of the rotor speed the modes were computed for.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState


LEVEL_BYTES = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
               3: DiagnosticStatus.STALE}

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"


def stamp_ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(ns):
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def root_load_wrenches(est, frame_id, stamp):
    """(real, imag) WrenchStamped of an estimate's root loads."""
    out = []
    for part in ("real", "imag"):
        m = WrenchStamped()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        r = est.root_loads
        m.wrench.torque.x = float(getattr(r["m_x"], part))
        m.wrench.torque.y = float(getattr(r["m_y"], part))
        m.wrench.torque.z = float(getattr(r["m_z"], part))
        m.wrench.force.y = float(getattr(r["v_y"], part))
        m.wrench.force.z = float(getattr(r["v_z"], part))
        out.append(m)
    return tuple(out)


def deflection_states(est, frame_id, stamp):
    """(real, imag) JointState of the pendulum angle amplitudes [rad]."""
    out = []
    for part in ("real", "imag"):
        m = JointState()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        for name, vals in est.pendulum_angles.items():
            for ang in ("theta1", "theta2"):
                m.name.append(f"{name}/{ang}")
                m.position.append(float(getattr(complex(vals.get(ang, 0j)), part)))
        out.append(m)
    return tuple(out)


def natural_frequency_state(modal, frame_id, stamp):
    m = JointState()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    W = modal.rotor_speed
    for k, mode in enumerate(modal.modes, 1):
        m.name.append(f"mode{k}_{mode.label}{'_PM' if mode.pendulum_mode else ''}")
        m.velocity.append(float(mode.frequency))
        m.position.append(float(mode.frequency / W) if W > 0 else 0.0)
    return m


def diagnostic_status(name, level, message, values, hardware_id="rotor_blade"):
    s = DiagnosticStatus()
    s.name = name
    s.level = LEVEL_BYTES[level]
    s.message = message
    s.hardware_id = hardware_id
    for k, v in values.items():
        if isinstance(v, float):
            v = f"{v:.6g}"
        s.values.append(KeyValue(key=str(k), value=str(v)))
    return s


def diagnostic_array(statuses, stamp):
    a = DiagnosticArray()
    a.header.stamp = stamp
    a.status = list(statuses)
    return a


def level_of(status):
    """Integer level of a DiagnosticStatus."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)
