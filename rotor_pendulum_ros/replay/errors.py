"""The replay's error: one line saying why it cannot run."""

from __future__ import annotations

from ..core.errors import RotorPendulumError


class ReplayError(RotorPendulumError):
    """The replay cannot run (nothing readable, an unsafe output folder, unknown topics)."""
