"""Numerical core of rotor_pendulum_ros (numpy and scipy only; no ROS, no config files).

Murthy & Hammond, "Vibration Analysis of Rotor Blades with Pendulum Absorbers" (1981):
transfer matrices of a rotating blade with coupled flap/lag/torsion, point relations of
spherical and simple pendulums and concentrated masses, natural modes, fan diagrams.
"""

from .errors import Cancelled, ConfigError, InputError, RotorPendulumError, SolverError
from .blade import Blade
from .absorbers import Absorber, AbsorberAtStation
from .loads import PointLoad, DistributedLoad, LoadCase
from .model import BladeSystem
from .modes import Mode, ModalResult, modal_analysis
from .fan import FanResult, fan_diagram
from .rotor import RotorConfig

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
    "system_for",
]


def system_for(config, rotor_speed=None, max_frequency=None):
    """The :class:`BladeSystem` of a config at its (or the given) rotor speed."""
    W = config.rotor_speed if rotor_speed is None else rotor_speed
    top = config.max_frequency if max_frequency is None else max_frequency
    return BladeSystem(
        config.blade, config.absorbers, W, top, extra_stations=config.loads.stations()
    )
