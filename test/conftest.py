"""Shared fixtures: the paper's cases, built once per session; a watchdog per test."""

import faulthandler
import os
import signal
import sys

from rotor_pendulum_ros.blas import single_threaded

# One BLAS thread, as the executables run (rotor_pendulum_ros.blas): on 10 x 10 matrices a
# second thread only spins, on the other test worker's core (pytest -n 2), costing an
# in-process analysis 1.5 times its wall time in CPU; the test's child processes inherit it.
single_threaded()

from hypothesis import settings  # noqa: E402
import pytest  # noqa: E402

from rotor_pendulum_ros.config import paper  # noqa: E402
from rotor_pendulum_ros.core import system_for  # noqa: E402
from rotor_pendulum_ros.core.modes import modal_analysis  # noqa: E402

from helpers import paper_config  # noqa: E402

# Property tests draw the same examples in every run (a red CI is a finding, never a
# dice roll); HYPOTHESIS_PROFILE=explore draws new ones.
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

# A test that hangs fails after this many seconds (with every thread's traceback on stderr)
# and the suite goes on: one hang must not eat CI's whole budget with no word of where.  The
# slowest test takes about a minute on a loaded 2-core machine; RPR_TEST_LIMIT_S=0 turns the
# watchdog off (a debugger).
TEST_LIMIT_S = float(os.environ.get("RPR_TEST_LIMIT_S", "600"))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """Run the test under a SIGALRM watchdog of TEST_LIMIT_S; a hang stuck in C, where the
    alarm's Python handler cannot run, ends the run 60 s later with the tracebacks."""
    if TEST_LIMIT_S <= 0:
        yield
        return

    def expire(signum, frame):
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        pytest.fail(f"ran longer than RPR_TEST_LIMIT_S={TEST_LIMIT_S:g} s: stopped", False)

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, TEST_LIMIT_S)
    faulthandler.dump_traceback_later(TEST_LIMIT_S + 60, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def pytest_collection_modifyitems(config, items):
    """With test workers (pytest-xdist, ``-n 2``) the slow tests go first, in file order
    (a stable sort): the longest jobs first keep both workers busy to the end, where in
    file order a worker could be left alone with a campaign or a demo at the end."""
    if getattr(config, "workerinput", None) is None and not getattr(
        config.option, "numprocesses", None
    ):
        return
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(scope="session")
def table1_modes():
    """Modal results of the four Table 1 columns."""
    out = {}
    for name in paper.TABLE1:
        cfg = paper_config(name)
        out[name] = modal_analysis(system_for(cfg), 450.0)
    return out


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """This checkout built with colcon into a temporary install (once per session)."""
    pytest.importorskip("rclpy")
    from colcon_install import colcon_build

    install = colcon_build(tmp_path_factory.mktemp("colcon"))
    if install is None:
        pytest.skip("colcon not installed")
    return install


@pytest.fixture(autouse=True)
def _no_process_outlives_its_test():
    """A node a test started with ``colcon_install.ros2_run`` ends with the test, passed
    or failed."""
    yield
    mod = sys.modules.get("colcon_install")
    if mod is not None:
        mod.kill_left_over()


# -- the validation matrix -------------------------------------------------------------------
_VALIDATION = []


@pytest.fixture
def validation(request):
    """``validation(case, source, tolerance, worst)``: assert ``worst <= tolerance`` and keep
    the row for VALIDATION.md (``tools/validation.py`` runs the tests with
    RPR_VALIDATION_JSON set and writes the table from the rows)."""

    def record(case, source, tolerance, worst, measure="relative"):
        worst = float(worst)
        _VALIDATION.append(
            {
                "case": case,
                "source": source,
                "tolerance": float(tolerance),
                "worst": worst,
                "measure": measure,
                "test": request.node.nodeid,
            }
        )
        assert worst <= tolerance, f"{case}: worst {worst:.3g} > tolerance {tolerance:.3g}"

    return record


def pytest_sessionfinish(session, exitstatus):
    out = os.environ.get("RPR_VALIDATION_JSON")
    if out:
        import json

        with open(out, "w") as fh:
            json.dump({"exitstatus": int(exitstatus), "rows": _VALIDATION}, fh, indent=1)
