"""ROS 2 style: flake8 with ament's configuration (99 columns, ament_flake8's ignore list)
over the package, the tests, the benchmark and the bag generator -- the test a ROS
package's ``test/test_flake8.py`` runs (``ament_flake8.main.main_with_errors``)."""
import os

import pytest

from helpers import ROOT

PATHS = ["rotor_pendulum_ros", "test", "benchmarks", "bags", "tools", "setup.py"]


@pytest.mark.slow
def test_flake8():
    main_with_errors = pytest.importorskip("ament_flake8.main").main_with_errors
    pytest.importorskip("flake8")
    old = os.getcwd()
    os.chdir(ROOT)
    try:
        rc, errors = main_with_errors(argv=PATHS)
    finally:
        os.chdir(old)
    assert rc == 0, f"{len(errors)} flake8 error(s):\n" + "\n".join(errors[:30])
