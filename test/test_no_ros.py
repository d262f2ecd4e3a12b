"""Replay on a laptop without ROS: a fresh venv made from requirements/base.txt alone plus the
package (no rclpy, no message packages): replay, reindex and the analyses work, their
outputs are read by rosbags there, and a failure is one line with exit status 2."""

import os
import shutil
import subprocess
import sys

import pytest

from helpers import ROOT

pytestmark = pytest.mark.xdist_group("bare_venv")  # one worker makes the venv (-n 2)


@pytest.fixture(scope="module")
def bare_venv(tmp_path_factory):
    base = tmp_path_factory.mktemp("bare")
    src = base / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".venv",
            ".git",
            "build",
            "install",
            "log",
            "out",
            "*.egg-info",
            "__pycache__",
            ".pytest_cache",
        ),
    )
    venv = base / "venv"
    # without pip of its own: this environment's pip installs into it (--python), which
    # spares the venv's ensurepip and the byte-compilation (--no-compile)
    subprocess.run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300
    )
    py = str(venv / "bin" / "python")
    env = _clean_env()
    pip = [sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-compile"]
    for args in (["-r", str(src / "requirements" / "base.txt")], ["--no-deps", str(src)]):
        p = subprocess.run(
            [*pip, "--disable-pip-version-check", *args],
            capture_output=True,
            text=True,
            timeout=900,
            env=env,
        )
        if p.returncode != 0:
            pytest.fail(p.stdout[-2000:] + p.stderr[-2000:])
    return venv


def _clean_env():
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "VIRTUAL_ENV", "LD_LIBRARY_PATH")
    }
    env["PYTHONNOUSERSITE"] = "1"
    return env


def _run(venv, *args, cwd):
    return subprocess.run(
        [str(venv / "bin" / "rotor-pendulum"), *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=_clean_env(),
        cwd=str(cwd),
    )


@pytest.mark.network
@pytest.mark.process
@pytest.mark.slow
def test_the_bare_venv_has_no_ros(bare_venv):
    p = subprocess.run(
        [str(bare_venv / "bin" / "python"), "-c", "import rclpy"],
        capture_output=True,
        text=True,
        env=_clean_env(),
    )
    assert p.returncode != 0 and "No module named 'rclpy'" in p.stderr


@pytest.mark.process
@pytest.mark.slow
def test_replay_and_reindex_without_ros(bare_venv, tmp_path):
    bag = os.path.join(ROOT, "bags", "sample_runup")
    p = _run(bare_venv, "replay", bag, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    csv = (tmp_path / "out" / "replay.csv").read_text().splitlines()
    assert csv[0].startswith("stamp_ns,time_s") and len(csv) > 1000
    # the outputs bag, read by rosbags in the same bare venv
    code = (
        "import sys; from rosbags.rosbag2 import Reader\n"
        "with Reader(sys.argv[1]) as r: print(sum(1 for _ in r.messages()))"
    )
    q = subprocess.run(
        [str(bare_venv / "bin" / "python"), "-c", code, str(tmp_path / "out" / "bag")],
        capture_output=True,
        text=True,
        env=_clean_env(),
    )
    assert q.returncode == 0 and int(q.stdout) > 1000, q.stderr
    # reindex of a copy whose metadata.yaml is gone (as after a SIGKILL)
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    (cut / "metadata.yaml").unlink()
    r = _run(bare_venv, "reindex", str(cut), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (cut / "metadata.yaml").is_file()


@pytest.mark.network
def test_analyses_without_ros_and_one_line_failures(bare_venv, tmp_path):
    assert _run(bare_venv, "modes", cwd=tmp_path).returncode == 0
    assert _run(bare_venv, "response", "--json", cwd=tmp_path).returncode == 0
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    p = _run(bare_venv, "replay", str(junk), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert (
        p.returncode == 2
        and len(p.stderr.strip().splitlines()) == 1
        and "Traceback" not in p.stderr
    ), p.stderr
    d = _run(
        bare_venv, "demo", "--out", str(tmp_path / "d"), cwd=tmp_path
    )  # needs ROS: says which module
    assert (
        d.returncode == 2 and "rclpy" in d.stderr and len(d.stderr.strip().splitlines()) == 1
    ), d.stderr
