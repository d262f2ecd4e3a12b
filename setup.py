"""ament_python package rotor_pendulum_ros.

The ROS 2 Python packages (rclpy, message packages) are not install_requires: a user with
an apt-installed Jazzy builds against the system rclpy with colcon.  Without a system
ROS, install them from PyPI with the ``ros`` extra or requirements/ros-jazzy.txt.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "rotor_pendulum_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/config/bmodes", sorted(glob("config/bmodes/*"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.xml"))),
        (f"share/{PACKAGE}/bags", ["bags/README.md"]),
        (f"share/{PACKAGE}/bags/sample_runup", sorted(glob("bags/sample_runup/*"))),
    ],
    install_requires=[
        "setuptools",
        "numpy",
        "scipy",
        "PyYAML",
        "matplotlib",
        "mcap>=1.6,<2",
        "rosbags>=0.10,<1",
    ],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]==7.1.6", "ros-jazzy-common-interfaces==5.3.6"],
        "test": ["pytest", "hypothesis", "mcap-ros2-support"],
        "campaign": ["dask[distributed]>=2024.8", "pyarrow>=15", "threadpoolctl>=3"],
    },
    package_data={PACKAGE: ["py.typed"]},  # PEP 561: the package is typed
    zip_safe=False,
    maintainer="rotor_pendulum_ros maintainers",
    maintainer_email="maintainers@rotor-pendulum.example.org",
    description=("Rotor blades with pendulum absorbers: transfer-matrix vibration analysis and "
                 "a ROS 2 estimator node"),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": ["rotor-pendulum = rotor_pendulum_ros.cli:main"]},
    # the node executables are plain scripts: a console script's wrapper imports
    # importlib.metadata before the entry point's signal handlers are in place
    scripts=["scripts/estimator", "scripts/managed_estimator"],
)
