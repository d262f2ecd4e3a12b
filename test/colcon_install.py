"""The package as a ROS user has it: built with colcon into a temporary install, its
executables resolved through the ament index exactly as ``ros2 run`` does, started as
processes with their own ROS_DOMAIN_ID and localhost-only discovery; and the subset of
the ROS 2 XML launch front end our launch files use (the launch package has no wheel
here), expanded into the processes ``ros2 launch`` would start."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import yaml

PKG = "rotor_pendulum_ros"
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def colcon_build(base):
    """``colcon build`` of this checkout into ``base``; the install folder."""
    colcon = shutil.which("colcon", path=os.path.dirname(sys.executable))
    if colcon is None:
        return None
    p = subprocess.run(
        [
            colcon,
            "--log-base",
            str(base / "log"),
            "build",
            "--base-paths",
            ROOT,
            "--build-base",
            str(base / "build"),
            "--install-base",
            str(base / "install"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=str(base),
    )
    assert p.returncode == 0, p.stdout + p.stderr
    return base / "install"


def ros2run_resolve(package, executable, prefix_path):
    """ros2run's rule: get_package_prefix(pkg), walk <prefix>/lib/<pkg> (skipping dot and
    underscore folders), keep executable files whose name equals ``executable``."""
    from ament_index_python.packages import get_package_prefix

    old = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = prefix_path
    try:
        prefix = get_package_prefix(package)
    finally:
        if old is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = old
    found = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, "lib", package)):
        dirnames[:] = sorted(d for d in dirnames if d[0] not in "._")
        for f in filenames:
            path = os.path.join(dirpath, f)
            if f == executable and os.access(path, os.X_OK):
                found.append(path)
    assert len(found) == 1, found
    return found[0]


def share_dir(install):
    from ament_index_python.packages import get_package_share_directory

    old = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = str(install / PKG)
    try:
        return get_package_share_directory(PKG)
    finally:
        if old is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = old


def env_for(install, domain_id):
    """The environment ``source install/setup.bash`` gives, with an isolated domain."""
    env = dict(os.environ)
    env.update(
        {
            "AMENT_PREFIX_PATH": str(install / PKG),
            "PYTHONPATH": os.pathsep.join(
                [
                    str(install / PKG / "lib" / "python3.11" / "site-packages"),
                    env.get("PYTHONPATH", ""),
                ]
            ),
            "ROS_DOMAIN_ID": str(domain_id),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "PYTHONUNBUFFERED": "1",
        }
    )
    return env


#: every process ros2_run started: conftest's teardown kills those a failed test left
STARTED = []


def ros2_run(install, executable, ros_args, domain_id, stderr_path):
    """``ros2 run rotor_pendulum_ros <executable> --ros-args ...`` as a process."""
    exe = ros2run_resolve(PKG, executable, str(install / PKG))
    err = open(stderr_path, "w+")
    proc = subprocess.Popen(
        [exe, "--ros-args", *ros_args],
        env=env_for(install, domain_id),
        stdout=subprocess.DEVNULL,
        stderr=err,
        start_new_session=True,
    )
    proc.err = err
    STARTED.append(proc)
    return proc


def kill_left_over():
    """SIGKILL the process group of every ros2_run process still running (a test that
    failed before it stopped them: they ran on for the rest of the suite, each a DDS
    participant in its test's domain); the pids killed."""
    import signal

    killed = []
    while STARTED:
        p = STARTED.pop()
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()
            killed.append(p.pid)
    return killed


# -- the launch XML subset ----------------------------------------------------------------
_SUB = re.compile(r"\$\((var|find-pkg-share) ([^)]+)\)")
KNOWN_TAGS = {"launch", "arg", "group", "push-ros-namespace", "include", "node", "param", "remap"}


class LaunchError(AssertionError):
    pass


def _subst(text, configs, install):
    def one(m):
        kind, name = m.group(1), m.group(2).strip()
        if kind == "var":
            if name not in configs:
                raise LaunchError(f"$(var {name}) is not a declared argument")
            return configs[name]
        if name != PKG:
            raise LaunchError(f"$(find-pkg-share {name}): only {PKG} is in the install")
        return share_dir(install)

    return _SUB.sub(one, text or "")


def expand_launch(path, install, args=None, configs=None, namespace=""):
    """The nodes a launch file starts: dicts with executable, name, namespace, params
    files, params, remaps (the rules of launch / launch_ros for the tags used)."""
    tree = ET.parse(path).getroot()
    if tree.tag != "launch":
        raise LaunchError(f"{path}: root tag {tree.tag}")
    configs = dict(configs or {})
    configs.update(args or {})
    return _walk(tree, install, configs, [namespace] if namespace else [], path)


def _walk(elem, install, configs, ns, path):
    nodes = []
    for child in elem:
        tag = child.tag
        if tag not in KNOWN_TAGS:
            raise LaunchError(f"{path}: tag <{tag}> is not in the subset this test interprets")
        if tag == "arg":
            name = child.get("name")
            if name not in configs:
                if child.get("default") is None:
                    raise LaunchError(f"{path}: argument {name} has no value and no default")
                configs[name] = _subst(child.get("default"), configs, install)
        elif tag == "push-ros-namespace":
            ns.append(_subst(child.get("namespace"), configs, install).strip("/"))
        elif tag == "group":  # scoped: configs and namespace restored after
            nodes += _walk(child, install, dict(configs), list(ns), path)
        elif tag == "include":
            file = _subst(child.get("file"), configs, install)
            if not os.path.isfile(file):
                raise LaunchError(f"{path}: included {file} does not exist")
            inc = dict(configs)  # includes are not scoped (ROS 2)
            for a in child:
                if a.tag != "arg":
                    raise LaunchError(f"{path}: <{a.tag}> inside <include>")
                inc[a.get("name")] = _subst(a.get("value"), configs, install)
            nodes += _walk(ET.parse(file).getroot(), install, inc, list(ns), file)
        elif tag == "node":
            n = {
                "package": child.get("pkg"),
                "executable": child.get("exec"),
                "name": _subst(child.get("name"), configs, install),
                "namespace": "/" + "/".join(p for p in ns if p),
                "params_files": [],
                "params": {},
                "remaps": [],
            }
            for sub in child:
                if sub.tag == "param" and sub.get("from") is not None:
                    f = _subst(sub.get("from"), configs, install)
                    if not os.path.isfile(f):
                        raise LaunchError(f"{path}: params file {f} does not exist")
                    n["params_files"].append(f)
                elif sub.tag == "param":
                    raw = _subst(sub.get("value"), configs, install)
                    val = yaml.safe_load(raw) if raw != "" else ""
                    n["params"][sub.get("name")] = (
                        raw if val is None else val
                    )  # launch_ros's typing
                elif sub.tag == "remap":
                    n["remaps"].append(
                        (
                            _subst(sub.get("from"), configs, install),
                            _subst(sub.get("to"), configs, install),
                        )
                    )
                else:
                    raise LaunchError(f"{path}: <{sub.tag}> inside <node>")
            nodes.append(n)
    return nodes


def node_command(n, install):
    """The command line launch_ros gives a node: the executable resolved as ros2 run does,
    ``__node``/``__ns`` remaps, the params files, the <param> values in a params file of
    their own (``/**``), the remaps."""
    exe = ros2run_resolve(n["package"], n["executable"], str(install / PKG))
    args = [exe, "--ros-args", "-r", f"__node:={n['name']}", "-r", f"__ns:={n['namespace']}"]
    for f in n["params_files"]:
        args += ["--params-file", f]
    if n["params"]:
        fd, tmp = tempfile.mkstemp(suffix=".yaml", prefix="launch_params_")
        with os.fdopen(fd, "w") as fh:
            yaml.safe_dump({"/**": {"ros__parameters": n["params"]}}, fh)
        args += ["--params-file", tmp]
    for a, b in n["remaps"]:
        args += ["-r", f"{a}:={b}"]
    return args
