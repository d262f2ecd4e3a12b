"""The node as `ros2 run` starts it: built with colcon, resolved through the ament index
exactly as ros2run does, run as a separate process with a params file and an isolated
ROS_DOMAIN_ID, stopped with SIGTERM / SIGINT (exit status 0)."""

import os
import signal
import subprocess

import pytest

from ros_harness import Peer, domain_id, read_bag, rclpy  # noqa: F401

from rotor_pendulum_ros.config import load_config, paper
from rotor_pendulum_ros.core.estimator import Estimator

from colcon_install import PKG, ros2run_resolve
from helpers import NAMES, CONFIG_DIR

# every test here talks over DDS; one worker builds the colcon install (-n 2)
pytestmark = [pytest.mark.network, pytest.mark.xdist_group("colcon")]


@pytest.fixture
def install(colcon_install):
    return colcon_install


def start(install, config, offset, extra=()):
    prefix = str(install / PKG)
    exe = ros2run_resolve(PKG, "estimator", prefix)
    env = dict(os.environ)
    env.update(
        {
            "AMENT_PREFIX_PATH": prefix,
            "PYTHONPATH": os.pathsep.join(
                [
                    str(install / PKG / "lib" / "python3.11" / "site-packages"),
                    env.get("PYTHONPATH", ""),
                ]
            ),
            "ROS_DOMAIN_ID": str(domain_id(offset)),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        }
    )
    args = [exe, "--ros-args", "--params-file", os.path.join(CONFIG_DIR, config), *extra]
    return (
        subprocess.Popen(
            args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
        ),
        exe,
    )


def talk(peer, proc, W, load):
    """Publish until the node's outputs arrive (discovery takes a few hundred ms)."""

    def got():
        return peer.outputs() >= 1

    for _ in range(100):
        peer.speed(W)
        peer.load(l_z=load)
        if peer.spin_until(got, timeout=0.2):
            return True
        assert proc.poll() is None, proc.stderr.read().decode()
    return got()


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_ros2run_resolved_node_in_its_own_process(install, tmp_path, sig):
    offset = 17 + int(sig)
    peer = Peer(tmp_path / "bag", discovery="LOCALHOST", offset=offset)
    node_bag = tmp_path / "node_bag"
    proc, exe = start(
        install, "paper_table2_blade.yaml", offset, ["-p", f"record_path:={node_bag}"]
    )
    assert exe.startswith(str(install)) and exe.endswith(os.path.join("lib", PKG, "estimator"))
    try:
        W, load = paper.OMEGA_360RPM, 500.0 * paper.LBF
        assert talk(peer, proc, W, load)
        got = peer.last_root()
        ref = Estimator(load_config(os.path.join(CONFIG_DIR, "paper_table2_blade.yaml"))).estimate(
            W, (0, 0, load)
        )
        for k in NAMES:
            assert got[k] == pytest.approx(ref.root_loads[k], rel=1e-12)
        assert [got[k].real for k in NAMES] == pytest.approx(
            paper.TABLE2["paper_table2_blade"], rel=1e-2
        )
        # the test's recorder writes in its own thread: wait for it to have every received
        # output (at once, unless a loaded machine holds that thread back for seconds)
        assert peer.spin_until(
            lambda: peer.recorder.counts["/root_loads/real"]
            >= len(peer.received["root_loads/real"]),
            timeout=60.0,
        ), "the test's own recorder did not catch up with what it received"
    finally:
        os.killpg(proc.pid, sig)
        try:
            rc = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
        err = proc.stderr.read().decode()
        peer.close()
    assert rc == 0, err
    assert "Traceback" not in err, err
    # the test's recording equals what it received; the node's own recording survived the signal
    rec = read_bag(tmp_path / "bag")["/root_loads/real"]
    assert [m.wrench.force.z for m in rec] == [
        m.wrench.force.z for m in peer.received["root_loads/real"]
    ]
    own = read_bag(node_bag)
    assert len(own["/root_loads/real"]) >= 1 and len(own["/rotor_speed"]) >= 1
    assert (node_bag / "metadata.yaml").exists()
