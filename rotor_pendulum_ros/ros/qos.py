"""rclpy QoS profiles of the topic contract's plain profiles (``contract.PROFILES``).

rclpy is imported inside the functions, so that this module loads without ROS.
"""

from __future__ import annotations

from ..contract import offered


def profile(topic, depth=None):
    """The rclpy ``QoSProfile`` of ``topic`` in the contract (``contract.offered``)."""
    return rclpy_profile(offered(topic), depth)


def rclpy_profile(profile, depth=None):
    """An rclpy ``QoSProfile`` of a profile dict (optionally with another queue depth)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history={
            "keep_last": HistoryPolicy.KEEP_LAST,
            "keep_all": HistoryPolicy.KEEP_ALL,
        }.get(profile["history"], HistoryPolicy.SYSTEM_DEFAULT),
        depth=int(profile["depth"] if depth is None else depth),
        reliability=(
            ReliabilityPolicy.RELIABLE
            if profile["reliability"] == "reliable"
            else ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL
            if profile["durability"] == "transient_local"
            else DurabilityPolicy.VOLATILE
        ),
    )


def profile_of_rclpy(qos):
    """The profile dict of an rclpy ``QoSProfile`` (what a publisher on the graph offers)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    history = {HistoryPolicy.KEEP_LAST: "keep_last", HistoryPolicy.KEEP_ALL: "keep_all"}
    return {
        # the graph reports no history of another node's publisher (UNKNOWN): rosbag2's
        # "unknown", never keep_all (which a player would take as a queue without bound)
        "history": history.get(qos.history, "unknown"),
        "depth": int(qos.depth),
        "reliability": (
            "reliable" if qos.reliability == ReliabilityPolicy.RELIABLE else "best_effort"
        ),
        "durability": (
            "transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"
        ),
    }


#: the policies a params file may override per topic, as rclpy's
#: ``QoSOverridingOptions.with_default_policies`` declares them
#: (``qos_overrides.<resolved topic>.<publisher|subscription>.<policy>``), and their rules
OVERRIDE_RULES = {
    "history": ("keep_last", "keep_all", "system_default"),
    "reliability": ("reliable", "best_effort", "system_default"),
    "depth": (1, 100_000),
}


def overriding_options():
    """The options under which the node makes each publisher and subscription: the
    ``qos_overrides.*`` of a params file apply to history, depth and reliability."""
    from rclpy.qos_overriding_options import QoSOverridingOptions

    return QoSOverridingOptions.with_default_policies()


def override_rule(name, value):
    """None if ``qos_overrides.<topic>.<entity>.<policy>: value`` is a value rclpy can
    apply, else the rule it breaks (checked before the entities are made: rclpy's own
    error is a KeyError or a type exception naming no key)."""
    policy = name.rsplit(".", 1)[-1]
    rule = OVERRIDE_RULES.get(policy)
    if rule is None:
        return None  # not one the node declares: reported as unused once the node runs
    if policy == "depth":
        lo, hi = rule
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            return f"must be an integer in [{lo}, {hi}] (queue depth)"
        return None
    if not isinstance(value, str) or value.lower() not in rule:
        return f"must be one of {', '.join(rule)}"
    return None
