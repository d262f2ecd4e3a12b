"""The QoS of every topic of the estimator: one table for the node's publishers and
subscriptions, its recorder and replay's output bag.

Plain data (no rclpy import at module level), so that replay and the bag tools, which run
without ROS, record the same ``offered_qos_profiles`` as the node offers.

Inputs are sensor data (best effort, volatile, a queue deep enough that a 1 kHz burst is
taken whole and coalesced by the node rather than dropped by the middleware); outputs are
reliable with a short queue (a consumer wants the newest estimate, not a backlog); the
natural frequencies are latched (transient local, depth 1) so a late subscriber gets the
current set.
"""

from __future__ import annotations

#: profile name -> history, depth, reliability, durability (rosbag2's spelling)
PROFILES = {
    "sensor_input": {
        "history": "keep_last",
        "depth": 100,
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

#: topic (relative to the node's namespace, or absolute) -> profile name
TOPICS = {
    "rotor_speed": "sensor_input",
    "harmonic_load": "sensor_input",
    "harmonic_load/quadrature": "sensor_input",
    "measured_root_loads": "sensor_input",
    "root_loads/real": "output",
    "root_loads/imag": "output",
    "pendulum_deflection/real": "output",
    "pendulum_deflection/imag": "output",
    "hub_loads/real": "output",
    "hub_loads/imag": "output",
    "estimated_load/real": "output",
    "estimated_load/imag": "output",
    "estimated_pendulum_deflection/real": "output",
    "estimated_pendulum_deflection/imag": "output",
    "estimated_hub_loads/real": "output",
    "estimated_hub_loads/imag": "output",
    "natural_frequencies": "latched",
    "/diagnostics": "output",
}


def offered(role):
    """The profile (a copy) of the estimator's topic ``role`` (a key of :data:`TOPICS`, or
    one of its per-order topics ``.../order_<k>/...``: the same profile); other topics (a
    user's own) are taken as reliable outputs."""
    import re

    base = re.sub(r"/order_\d+(?=/|$)", "", role)
    return dict(PROFILES[TOPICS.get(base, "output")])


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
