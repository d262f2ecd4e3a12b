"""Numerical core of rotor_pendulum_ros (numpy and scipy only; no ROS, no config files).

Murthy & Hammond, "Vibration Analysis of Rotor Blades with Pendulum Absorbers" (1981):
transfer matrices of a rotating blade with coupled flap/lag/torsion, point relations of
spherical and simple pendulums and concentrated masses, natural modes, fan diagrams, the
forced response, hub loads and the estimator behind the node and replay.  The names below
are the public API; the modules hold the rest (``core.tuning``, ``core.identify``,
``core.sensing``: imported when used, they bring scipy's optimisers and statistics).
"""

from .errors import Cancelled, ConfigError, InputError, RotorPendulumError, SolverError
from .blade import Blade
from .absorbers import Absorber, AbsorberAtStation
from .loads import PointLoad, DistributedLoad, LoadCase
from .model import BladeSystem
from .modes import Mode, ModalResult, modal_analysis
from .fan import FanResult, fan_diagram
from .rotor import RotorConfig
from .response import FrequencyResponse, forced_response
from .hub import HubHarmonic, hub_harmonics
from .settings import Settings
from .estimator import BatchEstimate, BatchOrdersEstimate, Estimate, Estimator, OrdersEstimate

__all__ = [
    "Cancelled",
    "ConfigError",
    "InputError",
    "RotorPendulumError",
    "SolverError",
    "Blade",
    "Absorber",
    "AbsorberAtStation",
    "PointLoad",
    "DistributedLoad",
    "LoadCase",
    "BladeSystem",
    "Mode",
    "ModalResult",
    "modal_analysis",
    "FanResult",
    "fan_diagram",
    "RotorConfig",
    "FrequencyResponse",
    "forced_response",
    "HubHarmonic",
    "hub_harmonics",
    "Settings",
    "Estimator",
    "Estimate",
    "OrdersEstimate",
    "BatchEstimate",
    "BatchOrdersEstimate",
    "system_for",
]


def system_for(
    config: RotorConfig,
    rotor_speed: float | None = None,
    max_frequency: float | None = None,
) -> BladeSystem:
    """The :class:`BladeSystem` of a config at its (or the given) rotor speed."""
    W = config.rotor_speed if rotor_speed is None else rotor_speed
    top = config.max_frequency if max_frequency is None else max_frequency
    return BladeSystem(
        config.blade, config.absorbers, W, top, extra_stations=config.loads.stations()
    )
