"""The estimator's input rules, shared by the ROS node and the bag replay (no ROS here).

A rotor-speed message is a JointState: Omega is the velocity of the joint named
``joint``; names and velocities must pair up; Omega finite and >= 0; its stamp not older
than the newest accepted one (a zero stamp means "now", the receive time).  A load is a
wrench (force xyz, torque xyz, all finite) giving the in-phase (or, on the quadrature
topic, out-of-phase) parts of q = torque.x, l_y = force.y, l_z = force.z; it is rejected
before any rotor speed.  Until the first wrench the config's point load at the load
station, if there is one, is the load.
"""
from __future__ import annotations

import math

from .errors import InputError
from .estimator import check_rotor_speed


class InputState:
    """Newest valid inputs; every ``on_*`` raises InputError for a message to reject."""

    def __init__(self, joint="main_rotor"):
        self.joint = joint
        self.speed = None            # (Omega, stamp_ns)
        self.load_re = None          # ((q, l_y, l_z), stamp_ns)
        self.load_im = ((0.0, 0.0, 0.0), 0)

    def on_rotor_speed(self, names, velocities, stamp_ns, estimator=None):
        names = list(names)
        if len(velocities) != len(names):
            raise InputError("rotor_speed", f"{len(names)} names, {len(velocities)} velocities",
                             "name and velocity arrays must have the same length")
        if self.joint not in names:
            raise InputError("rotor_speed", names[:5], f"has no joint named {self.joint!r}")
        v = float(velocities[names.index(self.joint)])
        W = estimator.check_speed(v) if estimator is not None else check_rotor_speed(v)
        if self.speed is not None and stamp_ns < self.speed[1]:
            raise InputError("rotor_speed", f"stamp {stamp_ns} ns",
                             f"older than the newest accepted ({self.speed[1]} ns)")
        self.speed = (W, int(stamp_ns))
        return W

    def on_load(self, force, torque, stamp_ns, quadrature=False):
        topic = "harmonic_load/quadrature" if quadrature else "harmonic_load"
        vals = tuple(force) + tuple(torque)
        if len(vals) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise InputError(topic, vals, "all wrench components must be finite")
        if self.speed is None:
            raise InputError(topic, "wrench", "arrived before any rotor speed")
        load = (float(torque[0]), float(force[1]), float(force[2]))
        if quadrature:
            self.load_im = (load, int(stamp_ns))
        else:
            self.load_re = (load, int(stamp_ns))
        return load

    def current(self, estimator):
        """(Omega, (q, l_y, l_z) complex, newest stamp_ns) or None if nothing to compute."""
        if self.speed is None:
            return None
        W, ns = self.speed
        if self.load_re is None:
            cfg = estimator.config
            st = estimator.settings.harmonic_load_station
            for p in cfg.loads.point:
                if abs(p.station - st) <= 1e-9 * cfg.blade.span:
                    return W, (p.q, p.l_y, p.l_z), ns
            return None
        (q, ly, lz), n1 = self.load_re
        (qi, lyi, lzi), n2 = self.load_im
        return W, (complex(q, qi), complex(ly, lyi), complex(lz, lzi)), max(ns, n1, n2)
