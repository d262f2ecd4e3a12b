"""The estimator's run-time settings (the node parameters that are not blade data) and
their rules (``core.rules.Key``; the node schema ``config.schema.NODE_SCHEMA`` holds them)."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .errors import ConfigError
from .rules import Key

#: the settings' rules, in the order the node declares them
SETTINGS_KEYS = (
    Key(
        name="harmonic_load_station",
        kind="double",
        unit="m",
        doc="station of the load on harmonic_load (NaN: the config's first "
        "point load, else the tip)",
        default=float("nan"),
        lo=0.0,
        hi="blade.span",
        extra="or NaN",
    ),
    Key(
        name="harmonic_orders",
        kind="int[]",
        unit="per rev",
        doc="blade orders served besides excitation.harmonic: each has its own load topic "
        "harmonic_load/order_<k> and outputs root_loads/order_<k>/..., and all orders "
        "make the hub loads (empty: excitation.harmonic only)",
        default=[],
        lo=1,
        hi=64,
        extra="distinct; needs excitation.frequency = 0",
    ),
    Key(
        name="frequency_tolerance",
        kind="double",
        unit="rad/s",
        doc="recompute natural frequencies when Omega moved more than " "this",
        default=0.5,
        lo=0.0,
        hi=100.0,
    ),
    Key(
        name="modes_hold",
        kind="double",
        unit="s",
        doc="recompute natural frequencies at the held speed once Omega has stayed "
        "within a tenth of frequency_tolerance this long",
        default=0.5,
        lo=0.0,
        hi=3600.0,
    ),
    Key(
        name="resonance_margin",
        kind="double",
        unit="-",
        doc="WARN when the excitation is within this fraction of a natural " "frequency",
        default=0.05,
        lo=0.0,
        hi=1.0,
        hi_open=True,
    ),
    Key(
        name="max_rotor_speed",
        kind="double",
        unit="rad/s",
        doc="faster rotor speeds are rejected as faults (NaN: twice " "rotor_speed, at least 10)",
        default=float("nan"),
        lo=0.0,
        hi=5000.0,
        lo_open=True,
        extra="or NaN",
    ),
    Key(
        name="max_stamp_lead",
        kind="double",
        unit="s",
        doc="a stamp further ahead of the node's clock is a fault",
        default=0.5,
        lo=0.0,
        hi=3600.0,
    ),
    Key(
        name="modal_timeout",
        kind="double",
        unit="s",
        doc="a natural-frequency computation taking longer is abandoned",
        default=30.0,
        lo=0.1,
        hi=3600.0,
    ),
)
_KEYS = {k.name: k for k in SETTINGS_KEYS}


@dataclass(frozen=True)
class Settings:
    """
    Run-time settings of the estimator: the node parameters that are not blade data.

    Their rules are :data:`SETTINGS_KEYS`. Its fields:

    * harmonic_load_station: station of the concentrated load the ``harmonic_load`` topic
      describes [m];
    * frequency_tolerance: natural frequencies are recomputed when the rotor speed has moved
      by more than this [rad/s];
    * modes_hold: ... and at a speed held (within a tenth of the tolerance) this long [s];
    * resonance_margin: WARN when the excitation lies within this fraction of a natural
      frequency;
    * max_rotor_speed: faster is a fault [rad/s];
    * max_stamp_lead: a stamp further ahead of the clock is a fault [s];
    * modal_timeout: a natural-frequency computation taking longer is abandoned [s];
    * orders: blade orders served besides ``excitation.harmonic`` (``harmonic_orders``: each
      with its own load, root loads and a share of the hub loads).
    """

    harmonic_load_station: float
    frequency_tolerance: float = 0.5
    resonance_margin: float = 0.05
    max_rotor_speed: float = 100.0
    modes_hold: float = 0.5
    max_stamp_lead: float = 0.5
    modal_timeout: float = 30.0
    orders: tuple = ()

    def validate(self, span: float) -> Settings:
        """Check every setting against its rule (``span``: the blade's): this, or ConfigError."""
        context = {"blade.span": span}
        for name in (
            "harmonic_load_station",
            "frequency_tolerance",
            "resonance_margin",
            "max_rotor_speed",
            "modes_hold",
            "max_stamp_lead",
            "modal_timeout",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(name, v, "must be a finite number")
            broken = _KEYS[name].check(v, context)
            if broken:
                raise ConfigError(name, v, broken)
        orders = list(self.orders)
        if any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in orders):
            raise ConfigError("harmonic_orders", orders, "must be integers (orders per rev)")
        broken = _KEYS["harmonic_orders"].check(orders) if orders else None
        if broken:
            raise ConfigError("harmonic_orders", orders, broken)
        if len(set(orders)) != len(orders):
            raise ConfigError("harmonic_orders", orders, "must not repeat an order")
        return self
