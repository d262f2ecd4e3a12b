"""The estimator's topic contract: every role, its default topic, type, QoS and direction.

One table (:data:`ROLES`), read by the node (its publishers and subscriptions), its
recorder, replay (input roles, output bag) and the command line (``--topics ROLE=TOPIC``).
Plain data: no rclpy import, so that replay and the bag tools, which run without ROS,
record the same ``offered_qos_profiles`` as the node offers (``ros.qos`` turns a profile
into an rclpy ``QoSProfile``).

A role's name is what ``--topics`` takes; its topic is the default name, relative to the
node's namespace (``/diagnostics`` is absolute).  Further blade orders k
(``harmonic_orders``) have per-order roles: the inputs ``harmonic_load/order_<k>`` and
``quadrature/order_<k>`` (topics ``harmonic_load/order_<k>[/quadrature]``), the outputs
``<base>/order_<k>/<part>`` (``root_loads/order_3/real``); a per-order topic has its base
role's type and QoS.  What the values on each topic mean (units, sign conventions) is in
:mod:`rotor_pendulum_ros.outputs`.

QoS: inputs are sensor data (best effort, volatile, a queue deep enough that a 1 kHz burst
is taken whole and coalesced by the node rather than dropped by the middleware; virtual
sensing's samples, none of which is superseded, a queue of 1,000); outputs
are reliable with a short queue (a consumer wants the newest estimate, not a backlog); the
natural frequencies are latched (transient local, depth 1) so a late subscriber gets the
current set.
"""

from __future__ import annotations

from dataclasses import dataclass
import re
from typing import Iterable, Mapping

from .io.msgdefs import DIAGNOSTIC_ARRAY, JOINT_STATE, WRENCH_STAMPED

__all__ = [
    "NODE_NAME",
    "NODE_FQN",
    "PROFILES",
    "ROLES",
    "Role",
    "hub_topic_orders",
    "input_roles",
    "input_topics",
    "load_topic",
    "offered",
    "order_topic",
    "output_topics",
    "parse_role",
    "role",
    "role_order",
]

#: the node's default name (``ros2 run rotor_pendulum_ros estimator``)
NODE_NAME = "rotor_vibration_estimator"
NODE_FQN = "/" + NODE_NAME

#: profile name -> history, depth, reliability, durability (rosbag2's spelling)
PROFILES: Mapping[str, Mapping[str, object]] = {
    "sensor_input": {
        "history": "keep_last",
        "depth": 100,
        "reliability": "best_effort",
        "durability": "volatile",
    },
    # virtual sensing's samples: each one counts in the demodulation (none is superseded),
    # so the queue holds 5 s at 200 Hz, 1 s at 1 kHz, through any pause of the executor
    "sensor_samples": {
        "history": "keep_last",
        "depth": 1000,
        "reliability": "best_effort",
        "durability": "volatile",
    },
    "output": {
        "history": "keep_last",
        "depth": 10,
        "reliability": "reliable",
        "durability": "volatile",
    },
    "latched": {
        "history": "keep_last",
        "depth": 1,
        "reliability": "reliable",
        "durability": "transient_local",
    },
}


@dataclass(frozen=True)
class Role:
    """
    One row of the contract.

    ``served``: when the node has the topic -- ``always``; ``orders`` (virtual sensing:
    with ``harmonic_orders``); ``hub`` (when some served order reaches the hub);
    ``pendulums`` (replay writes deflections only when the config has a pendulum).
    ``per_order``: further blade orders have their own topic of this role.
    """

    name: str
    topic: str
    msgtype: str
    qos: str
    direction: str
    served: str = "always"
    per_order: bool = False

    @property
    def profile(self) -> dict:
        """Return a copy of this role's QoS profile."""
        return dict(PROFILES[self.qos])


def _pair(base: str, msgtype: str, served: str, per_order: bool) -> tuple:
    return tuple(
        Role(f"{base}/{part}", f"{base}/{part}", msgtype, "output", "out", served, per_order)
        for part in ("real", "imag")
    )


#: every role of the estimator, inputs first, outputs in the order the node publishes
ROLES: tuple = (
    Role("rotor_speed", "rotor_speed", JOINT_STATE, "sensor_input", "in"),
    Role("harmonic_load", "harmonic_load", WRENCH_STAMPED, "sensor_input", "in", per_order=True),
    Role("quadrature", "harmonic_load/quadrature", WRENCH_STAMPED, "sensor_input", "in",
         per_order=True),
    Role("measured_root_loads", "measured_root_loads", WRENCH_STAMPED, "sensor_samples", "in",
         served="orders"),
    *_pair("root_loads", WRENCH_STAMPED, "always", True),
    *_pair("pendulum_deflection", JOINT_STATE, "pendulums", True),
    Role("natural_frequencies", "natural_frequencies", JOINT_STATE, "latched", "out"),
    Role("diagnostics", "/diagnostics", DIAGNOSTIC_ARRAY, "output", "out"),
    *_pair("estimated_load", WRENCH_STAMPED, "orders", False),
    *_pair("estimated_pendulum_deflection", JOINT_STATE, "orders", False),
    *_pair("estimated_hub_loads", WRENCH_STAMPED, "orders", False),
    *_pair("hub_loads", WRENCH_STAMPED, "hub", True),
)
_BY_NAME = {r.name: r for r in ROLES}
_BY_TOPIC = {r.topic: r for r in ROLES}
_ORDER = re.compile(r"/order_(\d+)(?=/|$)")
#: the rule of ``--topics ROLE=TOPIC`` (the input roles)
ROLE_RULE = (
    "must be ROLE=TOPIC with ROLE rotor_speed, harmonic_load, quadrature, "
    "measured_root_loads, harmonic_load/order_<k> or quadrature/order_<k>"
)


def role(name: str) -> Role:
    """Return the contract row of a role or topic ``name``; a per-order name gives its base row."""
    base = _ORDER.sub("", name.lstrip("/"))
    found = _BY_NAME.get(base) or _BY_TOPIC.get(base) or _BY_TOPIC.get("/" + base)
    if found is None:
        raise KeyError(name)
    return found


def offered(topic: str) -> dict:
    """
    Return the QoS profile (a copy) the estimator offers or takes on ``topic``.

    ``topic`` is a role or topic of :data:`ROLES`, or one of their per-order names (the
    same profile); another topic (a user's own) is taken as a reliable output.
    """
    try:
        return role(topic).profile
    except KeyError:
        return dict(PROFILES["output"])


def load_topic(order: int | None = None, quadrature: bool = False) -> str:
    """Return the load topic of the principal order (``order`` None) or of order ``order``."""
    base = "harmonic_load" if order is None else f"harmonic_load/order_{int(order)}"
    return base + "/quadrature" if quadrature else base


def order_topic(base: str, part: str, order: int | None = None) -> str:
    """``base/part`` for the principal order (``order`` None), else ``base/order_<k>/part``."""
    return f"{base}/{part}" if order is None else f"{base}/order_{int(order)}/{part}"


def hub_topic_orders(hub_orders: Iterable[int]) -> dict:
    """
    Map each fixed-frame order n to its topic order (None: the plain hub_loads topics).

    The plain topics carry the lowest vibratory order (n >= 1) reached, or the steady order
    0 when it is the only one; every other order is on hub_loads/order_<n>
    (hub_loads/order_0 the steady load).
    """
    orders = sorted(hub_orders)
    plain = next((n for n in orders if n >= 1), orders[0] if orders else None)
    return {n: (None if n == plain else n) for n in orders}


def role_order(name: str) -> tuple:
    """(order or None, quadrature) of an input role (``quadrature/order_3`` -> (3, True))."""
    if "/order_" in name:
        kind, k = name.split("/order_")
        return int(k), kind == "quadrature"
    return None, name == "quadrature"


def parse_role(name: str) -> str | None:
    """``name`` if it is an input role ``--topics`` takes, else None."""
    if name in ("rotor_speed", "harmonic_load", "quadrature", "measured_root_loads"):
        return name
    if re.fullmatch(r"(harmonic_load|quadrature)/order_[1-9][0-9]?", name):
        return name
    return None


def input_roles(orders: Iterable[int] = ()) -> dict:
    """{input role: default topic}: the principal ones and each further order's two."""
    out = {r.name: r.topic for r in ROLES if r.direction == "in"}
    for k in orders:
        out[f"harmonic_load/order_{k}"] = load_topic(k)
        out[f"quadrature/order_{k}"] = load_topic(k, True)
    return out


def input_topics(orders: Iterable[int] = ()) -> dict:
    """{topic: type} of the node's inputs; ``orders``: the further blade orders."""
    return {topic: role(name).msgtype for name, topic in input_roles(orders).items()}


def output_topics(
    orders: Iterable[int] = (),
    hub_orders: Iterable[int] = (),
    pendulums: bool = True,
    sensing: bool = False,
) -> dict:
    """
    {topic: type} of the estimator's outputs, in publication order.

    ``orders``: the further blade orders (their root loads and deflections);
    ``hub_orders``: the fixed-frame orders reached (``hub_topic_orders``);
    ``pendulums``: with the deflection topics; ``sensing``: with virtual sensing's.
    """
    orders, tags = list(orders), hub_topic_orders(hub_orders)
    out = {}
    for r in ROLES:
        if r.direction != "out" or (r.served == "pendulums" and not pendulums):
            continue
        if r.served == "orders" and not sensing:
            continue
        if r.served == "hub":
            base, part = r.name.rsplit("/", 1)
            for tag in tags.values():
                out[order_topic(base, part, tag)] = r.msgtype
            continue
        out[r.topic] = r.msgtype
    for r in ROLES:
        if r.per_order and r.direction == "out" and r.served != "hub":
            if r.served == "pendulums" and not pendulums:
                continue
            base, part = r.name.rsplit("/", 1)
            for k in orders:
                out[order_topic(base, part, k)] = r.msgtype
    return out
