"""ROS messages of the estimator's outputs, filled from the plain values of
:mod:`rotor_pendulum_ros.outputs` (the topic contract is documented there); replay encodes
the same values as CDR."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from .. import outputs

LEVEL_BYTES = {
    0: DiagnosticStatus.OK,
    1: DiagnosticStatus.WARN,
    2: DiagnosticStatus.ERROR,
    3: DiagnosticStatus.STALE,
}


def stamp_ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(ns):
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _wrench_pair(parts, frame_id, stamp):
    """(real, imag) WrenchStamped of ``parts(numpy.real | numpy.imag)`` -> (force, torque),
    each (1, 3) (``outputs``' mappings)."""
    out = []
    for part in (np.real, np.imag):
        force, torque = parts(part)
        m = WrenchStamped()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = map(float, force[0])
        m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = map(float, torque[0])
        out.append(m)
    return tuple(out)


def root_load_wrenches(est, frame_id, stamp):
    """(real, imag) WrenchStamped of an estimate's root loads."""
    return _wrench_pair(
        lambda part: outputs.root_load_parts(est.root_loads, part), frame_id, stamp
    )


def hub_wrenches(harmonic, frame_id, stamp):
    """(real, imag) WrenchStamped of one fixed-frame hub harmonic (``core.hub``)."""
    return _wrench_pair(lambda part: outputs.hub_parts(harmonic, part), frame_id, stamp)


def load_wrenches(estimate, frame_id, stamp):
    """(real, imag) WrenchStamped of an identified load {q, l_y, l_z: complex}: force.y =
    l_y, force.z = l_z [N], torque.x = q [N m] (the harmonic_load mapping)."""
    return _wrench_pair(lambda part: outputs.load_parts(estimate, part), frame_id, stamp)


def angle_states(angles, frame_id, stamp):
    """(real, imag) JointState of pendulum angles {absorber: {angle: complex}} [rad]."""
    names = outputs.deflection_names(angles)
    out = []
    for part in (np.real, np.imag):
        m = JointState()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.name = names
        m.position = [float(v) for v in outputs.deflection_parts(angles, part).ravel()]
        out.append(m)
    return tuple(out)


def deflection_states(est, frame_id, stamp):
    """(real, imag) JointState of an estimate's pendulum angle amplitudes [rad]."""
    return angle_states(est.pendulum_angles, frame_id, stamp)


def natural_frequency_state(modal, frame_id, stamp):
    m = JointState()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.name, m.position, m.velocity, m.effort = outputs.mode_fields(modal)
    return m


def diagnostic_status(status):
    """A DiagnosticStatus of an ``outputs.status`` dict."""
    s = DiagnosticStatus()
    s.name = status["name"]
    s.level = LEVEL_BYTES[status["level"]]
    s.message = status["message"]
    s.hardware_id = status["hardware_id"]
    s.values = [KeyValue(key=k, value=v) for k, v in status["values"].items()]
    return s


def diagnostic_array(statuses, stamp):
    a = DiagnosticArray()
    a.header.stamp = stamp
    a.status = [diagnostic_status(s) for s in statuses]
    return a


def level_of(status):
    """Integer level of a DiagnosticStatus."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)
