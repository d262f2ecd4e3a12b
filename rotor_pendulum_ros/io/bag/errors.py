"""The bag code's error."""

from __future__ import annotations

from ...core.errors import RotorPendulumError


class BagError(RotorPendulumError):
    """A bag cannot be written, or nothing of it can be read."""
