"""The rotor a configuration describes: one blade, its absorbers and loads, the rotor
speed, the excitation and the number of blades (built by ``config.build``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from .blade import Blade
from .loads import LoadCase


@dataclass
class RotorConfig:
    """What a configuration file describes."""

    blade: Blade
    absorbers: list
    rotor_speed: float
    max_frequency: float = 450.0
    loads: LoadCase = field(default_factory=LoadCase)
    harmonic: int = 4
    frequency: float = 0.0
    source: str = "<dict>"
    blades: int = 4

    def excitation_frequency(self, rotor_speed: float | None = None) -> float:
        W = self.rotor_speed if rotor_speed is None else rotor_speed
        return self.frequency if self.frequency > 0.0 else self.harmonic * W
