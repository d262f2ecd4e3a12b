"""Deployment as an integrator does it, against a colcon install started as ``ros2 run`` and
``ros2 launch`` would start it, observed by an independent rclpy client: launch files
installed and resolvable, a four-bladed rotor of namespaced instances, a namespaced,
renamed and remapped node that records its names and QoS as they are on the graph, a
``ros2 param dump`` loaded back, the lifecycle variant driven through its services, and
the main job from the install."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from ros_harness import Peer, RELIABLE, SENSOR, domain_id, rclpy  # noqa: F401  (skips)

from rotor_pendulum_ros.config import default_config, paper
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.ros import qos as Q

from colcon_install import (
    PKG,
    env_for,
    expand_launch,
    node_command,
    ros2_run,
    ros2run_resolve,
    share_dir,
)
from helpers import NAMES

# every test here talks over DDS; one worker builds the colcon install (-n 2)
pytestmark = [pytest.mark.network, pytest.mark.xdist_group("colcon")]

W0 = paper.OMEGA_360RPM


def _text(proc):
    proc.err.flush()
    with open(proc.err.name) as fh:
        return fh.read()


def _stop(*procs, sig=signal.SIGINT):
    codes = []
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, sig)
    for p in procs:
        try:
            codes.append(p.wait(timeout=60))  # a loaded machine: an event, not a speed
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            codes.append(None)
    return codes


class Client:
    """An independent rclpy client on the node's domain: raw names, its own pubs and subs."""

    def __init__(self, tmp_path, offset):
        self.peer = Peer(tmp_path / "client_bag", discovery="LOCALHOST", offset=offset)
        self.node = self.peer.node
        self.got = {}
        self._pubs = {}
        self._stamp = 1_000_000_000

    def sub(self, topic, msgtype, qos=RELIABLE):
        self.got.setdefault(topic, [])
        self.node.create_subscription(msgtype, topic, lambda m: self.got[topic].append(m), qos)

    def publish(self, topic, msg):
        if topic not in self._pubs:
            self._pubs[topic] = self.node.create_publisher(type(msg), topic, SENSOR)
        self._pubs[topic].publish(msg)

    def speed(self, topic, W):
        from sensor_msgs.msg import JointState
        from rotor_pendulum_ros.ros.messages import time_msg

        self._stamp += 1_000_000
        m = JointState(name=["main_rotor"], velocity=[float(W)])
        m.header.stamp = time_msg(self._stamp)
        self.publish(topic, m)

    def load(self, topic, l_z):
        from geometry_msgs.msg import WrenchStamped
        from rotor_pendulum_ros.ros.messages import time_msg

        self._stamp += 1_000_000
        m = WrenchStamped()
        m.header.stamp = time_msg(self._stamp)
        m.wrench.force.z = float(l_z)
        self.publish(topic, m)

    def spin(self, seconds):
        self.peer.spin(seconds)

    def spin_until(self, predicate, timeout=10.0):
        return self.peer.spin_until(predicate, timeout)

    def call(self, srv_type, name, request, timeout=10.0):
        cli = self.node.create_client(srv_type, name)
        assert cli.wait_for_service(timeout_sec=timeout), name
        fut = cli.call_async(request)
        assert self.spin_until(fut.done, timeout), name
        return fut.result()

    def close(self):
        self.peer.close()


def _root(real, imag):
    r, i = real.wrench, imag.wrench
    return {
        "m_x": complex(r.torque.x, i.torque.x),
        "m_y": complex(r.torque.y, i.torque.y),
        "m_z": complex(r.torque.z, i.torque.z),
        "v_y": complex(r.force.y, i.force.y),
        "v_z": complex(r.force.z, i.force.z),
    }


# -- launch files ---------------------------------------------------------------------------
@pytest.mark.process
def test_launch_files_are_installed_and_resolve(colcon_install):
    """``ros2 launch`` was not run here (no wheel of the launch package): the XML is parsed
    by the test's interpreter of the subset used (arg, group, push-ros-namespace, include,
    node, param, remap), every executable resolves through the ament index of the install,
    every params file and include exists, every $(var) is declared."""
    share = share_dir(colcon_install)
    for name in ("estimator.launch.xml", "rotor.launch.xml"):
        path = os.path.join(share, "launch", name)
        assert os.path.isfile(path), path
        nodes = expand_launch(path, colcon_install)
        for n in nodes:
            cmd = node_command(n, colcon_install)
            assert cmd[0] == ros2run_resolve(PKG, n["executable"], str(colcon_install / PKG))
    one = expand_launch(os.path.join(share, "launch", "estimator.launch.xml"), colcon_install)
    assert len(one) == 1 and one[0]["namespace"] == "/blade1"
    assert one[0]["params_files"] == [os.path.join(share, "config", "paper_table2_spherical.yaml")]
    assert one[0]["params"] == {"record_path": "", "use_sim_time": False}
    rotor = expand_launch(
        os.path.join(share, "launch", "rotor.launch.xml"), colcon_install, {"rotor": "heli"}
    )
    assert [n["namespace"] for n in rotor] == [f"/heli/blade{k}" for k in range(1, 5)]
    assert all(n["remaps"] == [("rotor_speed", "/heli/rotor_speed")] for n in rotor)


@pytest.mark.process
@pytest.mark.slow
def test_a_four_bladed_rotor_from_the_launch_file(colcon_install, tmp_path):
    """The rotor launch file's four estimators on one rotor-speed topic, each blade with its
    own load: each answers its own load (root loads of the estimator for that load) under
    its own namespace, with diagnostics named by its fully qualified name."""
    offset = 70
    share = share_dir(colcon_install)
    nodes = expand_launch(
        os.path.join(share, "launch", "rotor.launch.xml"), colcon_install, {"rotor": "heli"}
    )
    procs = []
    for k, n in enumerate(nodes):
        err = open(tmp_path / f"blade{k + 1}.err", "w+")
        p = subprocess.Popen(
            node_command(n, colcon_install),
            env=env_for(colcon_install, domain_id(offset)),
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )
        p.err = err
        procs.append(p)
    c = Client(tmp_path, offset)
    from geometry_msgs.msg import WrenchStamped
    from diagnostic_msgs.msg import DiagnosticArray

    try:
        for k in range(1, 5):
            c.sub(f"/heli/blade{k}/root_loads/real", WrenchStamped)
            c.sub(f"/heli/blade{k}/root_loads/imag", WrenchStamped)
        c.sub("/diagnostics", DiagnosticArray)
        loads = {k: 1000.0 * k for k in range(1, 5)}
        est = Estimator(default_config())
        refs = {k: est.estimate(W0, (0.0, 0.0, lz)).root_loads for k, lz in loads.items()}

        def answer(k):
            real = c.got[f"/heli/blade{k}/root_loads/real"]
            imag = c.got[f"/heli/blade{k}/root_loads/imag"]
            return _root(real[-1], imag[-1]) if real and imag else None

        def answered(k):
            # a blade answers its own load once its load has reached it: before that (or
            # with it lost on a loaded machine: best effort) it answers the config's
            got = answer(k)
            return got is not None and all(
                got[n] == pytest.approx(refs[k][n], rel=1e-12) for n in NAMES
            )

        t_end = time.monotonic() + 60
        while not all(answered(k) for k in loads) and time.monotonic() < t_end:
            c.speed("/heli/rotor_speed", W0)
            for k, lz in loads.items():
                c.load(f"/heli/blade{k}/harmonic_load", lz)
            c.spin(0.2)
            for p in procs:
                assert p.poll() is None, _text(p)
        for k in loads:
            got = answer(k)
            assert got is not None, k
            for name in NAMES:
                assert got[name] == pytest.approx(refs[k][name], rel=1e-12), (k, name)
        assert c.spin_until(
            lambda: {s.name for a in c.got["/diagnostics"] for s in a.status}
            >= {f"/heli/blade{k}/rotor_vibration_estimator: inputs" for k in loads},
            timeout=10,
        )
        hw = {s.hardware_id for a in c.got["/diagnostics"] for s in a.status}
        assert hw == {f"heli/blade{k}" for k in loads}
    finally:
        codes = _stop(*procs)
        c.close()
    assert codes == [0, 0, 0, 0], [_text(p) for p in procs]


# -- ros2 run with a namespace, a node name and a remap ---------------------------------------
@pytest.mark.process
@pytest.mark.slow
def test_a_remapped_namespaced_node_records_the_graph_names_and_qos(colcon_install, tmp_path):
    offset = 71
    bag = tmp_path / "node_bag"
    proc = ros2_run(
        colcon_install,
        "estimator",
        [
            "-r",
            "__ns:=/rotor1",
            "-r",
            "__node:=est_a",
            "-r",
            "rotor_speed:=/heli/rotor_speed",
            "-p",
            f"record_path:={bag}",
        ],
        domain_id(offset),
        tmp_path / "node.err",
    )
    c = Client(tmp_path, offset)
    from geometry_msgs.msg import WrenchStamped
    from diagnostic_msgs.msg import DiagnosticArray

    try:
        c.sub("/rotor1/root_loads/imag", WrenchStamped)
        c.sub("/diagnostics", DiagnosticArray)
        t_end = time.monotonic() + 30
        while not c.got["/rotor1/root_loads/imag"] and time.monotonic() < t_end:
            c.speed("/heli/rotor_speed", W0)
            c.load("/rotor1/harmonic_load", 2000.0)
            c.spin(0.2)
            assert proc.poll() is None, _text(proc)
        assert c.got["/rotor1/root_loads/imag"]
        assert c.spin_until(
            lambda: any(
                s.name == "/rotor1/est_a: inputs" for a in c.got["/diagnostics"] for s in a.status
            ),
            timeout=5,
        )
        assert {s.hardware_id for a in c.got["/diagnostics"] for s in a.status} == {"rotor1"}
        graph = {
            t: [
                Q.profile_of_rclpy(i.qos_profile)
                for i in c.node.get_publishers_info_by_topic(t)
                if i.node_name == "est_a"
            ]
            for t in ("/rotor1/root_loads/real", "/rotor1/natural_frequencies", "/diagnostics")
        }
        c.spin(1.5)  # a finished chunk
    finally:
        (rc,) = _stop(proc)
        c.close()
    assert rc == 0, _text(proc)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {
        t["topic_metadata"]["name"]: t["topic_metadata"] for t in meta["topics_with_message_count"]
    }
    assert set(topics) == {
        "/heli/rotor_speed",
        "/rotor1/harmonic_load",
        "/rotor1/harmonic_load/quadrature",
        "/rotor1/root_loads/real",
        "/rotor1/root_loads/imag",
        "/rotor1/pendulum_deflection/real",
        "/rotor1/pendulum_deflection/imag",
        "/rotor1/hub_loads/real",  # the 4/rev the default's order 4 gives 4 blades
        "/rotor1/hub_loads/imag",
        "/rotor1/measured_root_loads",  # virtual sensing's input and outputs (silent here)
        "/rotor1/estimated_load/real",
        "/rotor1/estimated_load/imag",
        "/rotor1/estimated_pendulum_deflection/real",
        "/rotor1/estimated_pendulum_deflection/imag",
        "/rotor1/estimated_hub_loads/real",
        "/rotor1/estimated_hub_loads/imag",
        "/rotor1/natural_frequencies",
        "/diagnostics",
    }
    for t, seen in graph.items():
        (offered,) = topics[t]["offered_qos_profiles"]
        assert seen, t
        for key in ("reliability", "durability"):
            assert offered[key] == seen[0][key], (t, key)
        role = t.split("/rotor1/")[-1] if t.startswith("/rotor1/") else t
        assert offered["depth"] == Q.offered(role.lstrip("/"))["depth"], t
    # an input: what the client's publisher offers (best effort), not the node's guess
    (offered,) = topics["/heli/rotor_speed"]["offered_qos_profiles"]
    assert offered["reliability"] == "best_effort"
    # ... and, as rosbag2 records another node's publisher, its history unknown (the graph
    # does not carry it) with depth 0 -- not the node's own keep_all guess
    assert (offered["history"], offered["depth"]) == ("unknown", 0)


# -- a parameter dump loaded back --------------------------------------------------------------
def _dump(c, fqn):
    """What ``ros2 param dump`` writes: every parameter, nested at the dots, under the
    node's fully qualified name."""
    from rcl_interfaces.srv import GetParameters, ListParameters
    from rclpy.parameter import parameter_value_to_python

    names = sorted(
        c.call(ListParameters, f"{fqn}/list_parameters", ListParameters.Request()).result.names
    )
    values = c.call(
        GetParameters, f"{fqn}/get_parameters", GetParameters.Request(names=names)
    ).values
    out = {}
    for n, v in zip(names, values):
        v = parameter_value_to_python(v)
        if v is not None and not isinstance(v, (str, bytes, bool, int, float)):
            v = list(v)  # unset (harmonic_orders): None, which ros2 param dump writes null
        d = out
        parts = n.split(".")
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = v
    return {fqn: {"ros__parameters": out}}, dict(
        zip(names, (parameter_value_to_python(v) for v in values))
    )


@pytest.mark.process
@pytest.mark.slow
def test_a_parameter_dump_loads_back_without_a_word(colcon_install, tmp_path):
    """use_sim_time, start_type_description_service and NaN defaults included: the node
    starts from its own dump with no warning and the same values."""
    offset = 72
    args = ["-r", "__ns:=/rotor1", "-r", "__node:=est_a", "-p", "use_sim_time:=true"]
    first = ros2_run(colcon_install, "estimator", args, domain_id(offset), tmp_path / "first.err")
    c = Client(tmp_path, offset)
    try:
        dump, before = _dump(c, "/rotor1/est_a")
        assert "use_sim_time" in before and "start_type_description_service" in before
        assert before["use_sim_time"] is True
        path = tmp_path / "est_a.yaml"
        path.write_text(yaml.dump(dump, default_flow_style=False))
        assert _stop(first) == [0], _text(first)
        second = ros2_run(
            colcon_install,
            "estimator",
            ["-r", "__ns:=/rotor1", "-r", "__node:=est_a", "--params-file", str(path)],
            domain_id(offset),
            tmp_path / "second.err",
        )
        try:
            _, after = _dump(c, "/rotor1/est_a")
        finally:
            codes = _stop(second)
    finally:
        c.close()
    assert codes == [0]
    text = _text(second)
    assert "topics:" in text
    assert not [
        ln for ln in text.splitlines() if "WARN" in ln or "ERROR" in ln or "FATAL" in ln
    ], text
    for k, v in before.items():
        if isinstance(v, float) and v != v:
            assert after[k] != after[k], k
        elif v is None:  # unset (harmonic_orders), dumped as null: unset again
            assert after[k] is None, k
        else:
            assert (
                list(after[k]) if not isinstance(v, (str, bool, int, float)) else after[k]
            ) == (list(v) if not isinstance(v, (str, bool, int, float)) else v), k


# -- the lifecycle variant ----------------------------------------------------------------------
@pytest.mark.process
@pytest.mark.slow
def test_the_managed_node_through_the_lifecycle_services(colcon_install, tmp_path):
    """As ``ros2 lifecycle set`` calls them: unconfigured at start (no outputs); a broken
    config fails configure and leaves it unconfigured; configure and activate give the
    estimator of the configured blade; deactivate stops the outputs; after cleanup the
    blade data changes (GJ doubled) and the next configure takes it without a restart."""
    from geometry_msgs.msg import WrenchStamped
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    offset = 73
    proc = ros2_run(
        colcon_install,
        "managed_estimator",
        ["-r", "__node:=est_m"],
        domain_id(offset),
        tmp_path / "managed.err",
    )
    c = Client(tmp_path, offset)
    cfg = default_config()

    def state():
        return c.call(
            GetState, "/est_m/get_state", GetState.Request(), timeout=30
        ).current_state.id

    def change(tid):
        return c.call(
            ChangeState, "/est_m/change_state", ChangeState.Request(transition=Transition(id=tid))
        ).success

    def set_params(**kw):
        r = c.call(
            SetParameters,
            "/est_m/set_parameters",
            SetParameters.Request(
                parameters=[
                    Parameter(k.replace("__", "."), value=v).to_parameter_msg()
                    for k, v in kw.items()
                ]
            ),
        )
        assert all(x.successful for x in r.results), [x.reason for x in r.results]

    def answers(timeout):
        n = len(c.got["/root_loads/imag"])
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            c.speed("/rotor_speed", W0)
            c.load("/harmonic_load", 1500.0)
            c.spin(0.1)
            if len(c.got["/root_loads/imag"]) > n:
                return True
        return False

    try:
        c.sub("/root_loads/real", WrenchStamped)
        c.sub("/root_loads/imag", WrenchStamped)
        assert state() == State.PRIMARY_STATE_UNCONFIGURED
        assert not answers(1.0)
        stations = list(cfg.blade.stations)
        set_params(blade__stations=list(reversed(stations)))  # not from 0 to the span
        assert not change(Transition.TRANSITION_CONFIGURE)
        assert state() == State.PRIMARY_STATE_UNCONFIGURED
        assert "configure failed" in _text(proc) and "blade.stations" in _text(proc)
        set_params(blade__stations=stations)
        assert change(Transition.TRANSITION_CONFIGURE), _text(proc)
        assert state() == State.PRIMARY_STATE_INACTIVE
        assert not answers(1.0)
        assert change(Transition.TRANSITION_ACTIVATE) and state() == State.PRIMARY_STATE_ACTIVE
        assert answers(20.0)
        got = _root(c.got["/root_loads/real"][-1], c.got["/root_loads/imag"][-1])
        ref = Estimator(cfg).estimate(W0, (0.0, 0.0, 1500.0)).root_loads
        assert all(got[k] == pytest.approx(ref[k], rel=1e-12) for k in NAMES)
        assert change(Transition.TRANSITION_DEACTIVATE) and state() == State.PRIMARY_STATE_INACTIVE
        c.spin(0.3)
        assert not answers(1.0)
        assert (
            change(Transition.TRANSITION_CLEANUP) and state() == State.PRIMARY_STATE_UNCONFIGURED
        )
        set_params(blade__gj=[2.0 * g for g in cfg.blade.gj])
        assert change(Transition.TRANSITION_CONFIGURE) and change(Transition.TRANSITION_ACTIVATE)
        assert answers(20.0)
        got = _root(c.got["/root_loads/real"][-1], c.got["/root_loads/imag"][-1])
        from dataclasses import replace

        stiff = replace(cfg, blade=replace(cfg.blade, gj=2.0 * np.asarray(cfg.blade.gj)))
        ref2 = Estimator(stiff).estimate(W0, (0.0, 0.0, 1500.0)).root_loads
        assert all(got[k] == pytest.approx(ref2[k], rel=1e-12) for k in NAMES)
        assert abs(ref2["m_x"] - ref["m_x"]) > 1e-3 * abs(ref["m_x"])  # the change shows
        assert change(Transition.TRANSITION_DEACTIVATE)
        assert change(Transition.TRANSITION_INACTIVE_SHUTDOWN)
        assert state() == State.PRIMARY_STATE_FINALIZED
    finally:
        (rc,) = _stop(proc)
        c.close()
    assert rc == 0, _text(proc)


# -- the main job from the install ----------------------------------------------------------------
@pytest.mark.process
@pytest.mark.slow
def test_the_main_job_runs_from_the_install(colcon_install, tmp_path):
    """``rotor-pendulum demo`` as installed: the sample bag comes from the install's share."""
    exe = ros2run_resolve(PKG, "rotor-pendulum", str(colcon_install / PKG))
    env = env_for(colcon_install, domain_id(74))
    p = subprocess.run(
        [sys.executable, exe, "demo", "--rate", "12", "--out", str(tmp_path / "demo")],
        env=env,
        cwd=str(tmp_path),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert os.path.join(share_dir(colcon_install), "bags", "sample_runup") in p.stdout + p.stderr
    assert (tmp_path / "demo" / "replay" / "replay.csv").is_file()


# -- the executables' first imports -------------------------------------------------------------
@pytest.mark.process
@pytest.mark.parametrize("executable", ["estimator", "managed_estimator"])
def test_the_installed_executable_imports_the_entry_point_first(colcon_install, executable):
    """The executable ``ros2 run`` finds imports the entry point (which installs the signal
    handlers as its first act) before anything else of its own: no importlib.metadata, the
    console-script wrapper's first import, whose scan of every installed distribution left
    a signal in the first 0.1-0.25 s of a start to end it with a traceback.  Read from the
    interpreter's own import log (PYTHONPROFILEIMPORTTIME); the node is stopped at once by
    an unknown parameter (exit 2)."""
    exe = ros2run_resolve(PKG, executable, str(colcon_install / PKG))
    env = dict(env_for(colcon_install, domain_id(73)), PYTHONPROFILEIMPORTTIME="1")
    p = subprocess.run([exe, "--ros-args", "-p", "no_such_key:=1"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr[-2000:]
    imported = [ln.rsplit("|", 1)[1].strip() for ln in p.stderr.splitlines()
                if ln.startswith("import time:") and "|" in ln]
    entry = imported.index("rotor_pendulum_ros.ros.entry")
    before = set(imported[:entry])
    assert "importlib.metadata" not in before and "numpy" not in before, sorted(before)
