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
        history=(
            HistoryPolicy.KEEP_LAST
            if profile["history"] == "keep_last"
            else HistoryPolicy.KEEP_ALL
        ),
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

    return {
        "history": "keep_last" if qos.history == HistoryPolicy.KEEP_LAST else "keep_all",
        "depth": int(qos.depth),
        "reliability": (
            "reliable" if qos.reliability == ReliabilityPolicy.RELIABLE else "best_effort"
        ),
        "durability": (
            "transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"
        ),
    }
