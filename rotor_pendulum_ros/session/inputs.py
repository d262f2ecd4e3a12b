"""The estimator's input rules, shared by the ROS node and the bag replay (no ROS here).

A rotor-speed message is a JointState: Omega is the velocity of the joint named
``joint``; names and velocities must pair up; Omega finite and >= 0.  A load is a wrench
(force xyz, torque xyz, all finite) giving the in-phase (or, on the quadrature topic,
out-of-phase) parts of q = torque.x, l_y = force.y, l_z = force.z, each at most MAX_LOAD
in magnitude; it is rejected before any rotor speed.  Until the first wrench the config's
point load at the load station, if there is one, is the load.  Each further blade order
k (``harmonic_orders``) has its own topics ``harmonic_load/order_<k>`` (and
``/quadrature``), with the same rules; an order without a wrench yet carries no load.

Stamps (``now_ns`` is the receiver's clock: the node's clock, sim time included, or a
bag record's log time; 0 means "no clock yet" and disables the clock rules):

* a zero stamp means "now" (the caller passes the receive time);
* a stamp more than ``max_lead_ns`` ahead of the clock is a fault and rejected;
* a message is stale, and rejected, when its stamp is older than the newest accepted one
  of its topic -- where an accepted stamp counts at most as "now" (its receive time), so
  that one message stamped ahead of the clock can never hold back the ones after it;
* when the clock itself jumps back by more than ``max_lead_ns`` (a simulation reset, a
  bag played again, ``use_sim_time`` switched on) the ordering starts afresh, and the
  inputs held from before count as stamped 0: an output carries the stamp of the newest
  input it used on the current clock.
"""

from __future__ import annotations

import math

from ..contract import load_topic
from ..core.errors import InputError
from ..core.estimator import check_rotor_speed

#: default largest lead of a stamp over the receiver's clock [ns]
MAX_STAMP_LEAD_NS = 500_000_000
#: largest magnitude of a load component taken from a message (the config schema's rule
#: for load amplitudes): beyond it the wrench is a fault, not a load [N, N m]
MAX_LOAD = 1e9


class InputState:
    """Newest valid inputs; every ``on_*`` raises InputError for a message to reject."""

    def __init__(self, joint="main_rotor", max_lead_ns=MAX_STAMP_LEAD_NS):
        self.joint = joint
        self.max_lead_ns = int(max_lead_ns)
        self.speed = None  # (Omega, stamp_ns)
        self.load_re = None  # ((q, l_y, l_z), stamp_ns)
        self.load_im = ((0.0, 0.0, 0.0), 0)
        self.order_loads = {}  # order -> [in-phase, quadrature], each ((q, l_y, l_z), ns)
        self._keys = {}  # topic -> ordering key of its newest accepted stamp
        self.clock_resets = 0

    def _order(self, topic, stamp_ns, now_ns):
        """The ordering key of an acceptable stamp, or InputError (see the module doc)."""
        stamp_ns = int(stamp_ns)
        now_ns = int(now_ns or 0)
        last = self._keys.get(topic)
        if now_ns > 0:
            lead = stamp_ns - now_ns
            if lead > self.max_lead_ns:
                raise InputError(
                    topic,
                    f"stamp {stamp_ns} ns",
                    f"is {lead * 1e-9:.3g} s ahead of the clock ({now_ns} ns); more than "
                    f"{self.max_lead_ns * 1e-9:g} s ahead is a fault",
                )
            if last is not None and now_ns + self.max_lead_ns < last:
                self._restart()
                last = None
            key = min(stamp_ns, now_ns)
        else:
            key = stamp_ns
        if last is not None and stamp_ns < last:
            raise InputError(
                topic, f"stamp {stamp_ns} ns", f"older than the newest accepted ({last} ns)"
            )
        return key

    def _restart(self):
        """The clock went back (a simulation reset, a bag played again): the ordering
        starts afresh, and the inputs held from before count as stamped 0, so that an
        output carries the stamp of the newest input on the current clock."""
        self._keys.clear()
        self.clock_resets += 1
        if self.speed is not None:
            self.speed = (self.speed[0], 0)
        if self.load_re is not None:
            self.load_re = (self.load_re[0], 0)
        self.load_im = (self.load_im[0], 0)
        for pair in self.order_loads.values():
            pair[:] = [(v, 0) for v, _ in pair]

    def on_rotor_speed(self, names, velocities, stamp_ns, estimator=None, now_ns=0):
        names = list(names)
        if len(velocities) != len(names):
            raise InputError(
                "rotor_speed",
                f"{len(names)} names, {len(velocities)} velocities",
                "name and velocity arrays must have the same length",
            )
        if self.joint not in names:
            raise InputError("rotor_speed", names[:5], f"has no joint named {self.joint!r}")
        v = float(velocities[names.index(self.joint)])
        W = estimator.check_speed(v) if estimator is not None else check_rotor_speed(v)
        key = self._order("rotor_speed", stamp_ns, now_ns)
        self._keys["rotor_speed"] = key
        self.speed = (W, int(stamp_ns))
        return W

    def on_load(self, force, torque, stamp_ns, quadrature=False, now_ns=0, order=None):
        """A load wrench of the principal order (``order`` None) or of blade order
        ``order`` (its own topic)."""
        topic = load_topic(order, quadrature)
        vals = tuple(force) + tuple(torque)
        if len(vals) != 6 or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in vals
        ):
            raise InputError(topic, vals, "all wrench components must be finite")
        load = (float(torque[0]), float(force[1]), float(force[2]))
        if max(abs(v) for v in load) > MAX_LOAD:
            raise InputError(
                topic, load, f"a load component exceeds {MAX_LOAD:g} (torque.x, force.y, force.z)"
            )
        if self.speed is None:
            raise InputError(topic, "wrench", "arrived before any rotor speed")
        key = self._order(topic, stamp_ns, now_ns)
        self._keys[topic] = key
        if order is not None:
            pair = self.order_loads.setdefault(int(order), [((0.0, 0.0, 0.0), 0)] * 2)
            pair[1 if quadrature else 0] = (load, int(stamp_ns))
        elif quadrature:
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

    def current_orders(self, estimator):
        """(Omega, {order: (q, l_y, l_z) complex}, newest stamp_ns) over the estimator's
        orders, or None if nothing to compute: the principal order's load as
        :meth:`current` (none yet: no load), each other order's newest wrenches (none yet:
        no load); nothing to compute until some order has a load."""
        if self.speed is None:
            return None
        base = self.current(estimator)
        orders = estimator.orders
        if not orders:
            return None if base is None else (base[0], {None: base[1]}, base[2])
        W, ns = self.speed
        loads = {}
        if base is not None:
            loads[orders[0]] = base[1]
            ns = base[2]
        for k in orders[1:]:
            pair = self.order_loads.get(k)
            if pair is None:
                continue
            (re, n1), (im, n2) = pair
            loads[k] = tuple(complex(a, b) for a, b in zip(re, im))
            ns = max(ns, n1, n2)
        if not loads:
            return None
        return W, loads, ns
