"""Configuration: the schema, params-file reading, the paper's cases and the reference.

``config.schema``: every key with its rule; ``config.paramfile``: ROS 2 parameters files
read by rcl's rules; ``config.build``: flat parameters into the core's objects (a
:class:`~rotor_pendulum_ros.core.rotor.RotorConfig`, an ``Estimator``); ``config.paper``:
the paper's cases, the shipped ``config/*.yaml`` and the embedded default;
``config.markdown``: the generated reference tables.
"""

from .build import (
    config_from_parameters,
    default_config,
    estimator_from_parameters,
    flat_parameters,
    load_config,
    load_parameters,
    parameters_from_yaml,
)

__all__ = [
    "config_from_parameters",
    "default_config",
    "estimator_from_parameters",
    "flat_parameters",
    "load_config",
    "load_parameters",
    "parameters_from_yaml",
]
