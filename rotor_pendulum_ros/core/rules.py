"""Parameter rules as data: a name, a type, a unit, a structured range and a meaning.

The rule of a key (``Key``) gives the text a user reads (``Key.rule``), the check the
code makes (``Key.check``) and the range a ROS parameter descriptor carries
(``Key.bounds``), from one definition.  The configuration schema (``config.schema``) and
the estimator's settings (``core.settings``) are written with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REQUIRED = object()


@dataclass(frozen=True)
class Key:
    """One parameter: type, unit, structured rule, default and meaning.

    The rule is data: a range ``lo`` .. ``hi`` (numbers, or the name of another key whose
    value bounds it, e.g. ``"blade.span"``), open at an end with ``lo_open``/``hi_open``,
    plus ``extra`` words for what a range cannot say.  The documented rule text, the core's
    checks and the node's parameter descriptors all come from it.  The bounds are
    physical plausibility: a value outside them is a typo or a fault, not a rotor.
    """

    name: str
    kind: str  # 'double', 'double[]', 'int', 'string', 'string[]', 'double or double[]'
    unit: str
    doc: str
    default: object = REQUIRED
    lo: object = None
    hi: object = None
    lo_open: bool = False
    hi_open: bool = False
    extra: str = ""
    choices: tuple = ()

    @property
    def rule(self):
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.lo is not None and self.hi is not None:
            parts.append(
                f"{_num(self.lo)} {'<' if self.lo_open else '<='} x "
                f"{'<' if self.hi_open else '<='} "
                f"{_num(self.hi)}"
            )
        elif self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {_num(self.lo)}")
        elif self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {_num(self.hi)}")
        if self.extra:
            parts.append(self.extra)
        return ", ".join(parts) or ("-" if self.kind.startswith("string") else "finite")

    def bounds(self, context=None):
        """(lo, hi) as numbers, references resolved in ``context`` ({key: value})."""

        def val(b):
            if isinstance(b, str):
                v = (context or {}).get(b)
                return (
                    float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
                )
            return None if b is None else float(b)

        return val(self.lo), val(self.hi)

    def check(self, value, context=None):
        """None if every number in ``value`` lies in the range, else the rule it breaks."""
        lo, hi = self.bounds(context)
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        bad = (lo is not None and np.any(arr <= lo if self.lo_open else arr < lo)) or (
            hi is not None and np.any(arr >= hi if self.hi_open else arr > hi)
        )
        if not bad:
            return None
        rule = self.rule
        if lo is not None and isinstance(self.lo, str):
            rule = rule.replace(self.lo, f"{self.lo} = {lo:g}")
        if hi is not None and isinstance(self.hi, str):
            rule = rule.replace(self.hi, f"{self.hi} = {hi:g}")
        return f"must be {rule}" + ("" if self.unit in ("-", "") else f" [{self.unit}]")


def _num(v):
    return v if isinstance(v, str) else f"{v:g}"
