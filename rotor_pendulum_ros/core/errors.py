"""Typed errors of the numerical core.

Every error raised for bad input is a :class:`ConfigError` whose message names the
field, the offending value and the rule it breaks, on one line, so that the command line
and the ROS node can report it verbatim.
"""


class RotorPendulumError(Exception):
    """Base class of all errors raised on purpose by rotor_pendulum_ros."""


class _FieldError(RotorPendulumError, ValueError):
    """An error about one field: ``<field>: <value> is invalid: <rule>``."""

    def __init__(self, field, value, rule):
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field}: {value!r} is invalid: {rule}")


class ConfigError(_FieldError):
    """Bad input: a missing key, a wrong type or a value that breaks a rule."""


class SolverError(RotorPendulumError, RuntimeError):
    """A numerical procedure could not deliver the accuracy it promises."""


class InputError(_FieldError):
    """A run-time input (a message) that cannot be used; the node rejects it and goes on."""
