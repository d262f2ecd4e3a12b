"""Typed errors of the numerical core.

Every error raised for bad input is a :class:`ConfigError` whose message names the
field, the offending value and the rule it breaks, on one line, so that the command line
and the ROS node can report it verbatim.
"""


class RotorPendulumError(Exception):
    """Base class of all errors raised on purpose by rotor_pendulum_ros."""


def brief(value, limit=120):
    """A bounded repr for messages: long strings and sequences are cut (a hostile value
    is never formatted whole), and the text stays on one line."""
    if isinstance(value, (list, tuple)) and len(value) > 8:
        head = ", ".join(brief(v, 24) for v in list(value[:6]))
        text = f"[{head}, ... ({len(value)} items)]"
    elif isinstance(value, str) and len(value) > limit:
        text = repr(value[:limit]) + f"... ({len(value)} characters)"
    else:
        try:
            text = repr(value)
        except Exception:  # a value whose repr fails or is too deep
            text = f"<{type(value).__name__}>"
    text = text.replace("\n", " ")
    return text if len(text) <= limit else text[:limit] + "..."


class _FieldError(RotorPendulumError, ValueError):
    """An error about one field: ``<field>: <value> is invalid: <rule>`` (one line, the
    value shortened)."""

    def __init__(self, field, value, rule):
        self.field = field
        self.value = value
        self.rule = rule
        name = " ".join(str(field).split())
        name = name if len(name) <= 200 else name[:200] + "..."
        super().__init__(f"{name}: {brief(value)} is invalid: {rule}")


class ConfigError(_FieldError):
    """Bad input: a missing key, a wrong type or a value that breaks a rule."""


class SolverError(RotorPendulumError, RuntimeError):
    """A numerical procedure could not deliver the accuracy it promises."""


class Cancelled(RotorPendulumError):
    """A computation given up on request (a newer one supersedes it, or its time ran out)."""


class InputError(_FieldError):
    """A run-time input (a message) that cannot be used; the node rejects it and goes on."""
