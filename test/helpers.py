"""What several test modules share: paths, the paper's configs, the command line in a
subprocess, small bags, the independent bag reader and oracles written once.

Oracles here are independent of the code under test: the Euler-Bernoulli roots
(``BL``), the time-domain blade sum of the hub loads (:func:`time_domain_hub`).
ROS helpers (which need rclpy) are in ``ros_harness``; the finite-element oracle in
``fe_model``.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
import subprocess
import sys
import tempfile

import numpy as np

from rotor_pendulum_ros.config import config_from_parameters, flat_parameters, paper
from rotor_pendulum_ros.contract import offered
from rotor_pendulum_ros.core import Blade

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
CONFIG_DIR = os.path.join(ROOT, "config")
SAMPLE = os.path.join(ROOT, "bags", "sample_runup")
#: the five root loads (the paper's Table 2 order)
NAMES = ("m_x", "m_z", "m_y", "v_y", "v_z")
#: roots beta_n L of the clamped-free Euler-Bernoulli beam, cos(x) cosh(x) = -1
BL = [1.875104068711961, 4.694091132974175, 7.854757438237613, 10.99554073487547]


def paper_config(name):
    """The RotorConfig of a shipped paper case (``config.paper.cases``)."""
    return config_from_parameters(flat_parameters(paper.cases()[name]), source=name)


def run(*args, check_rc=None):
    """``rotor-pendulum ARGS`` in a subprocess (``python -m``); the CompletedProcess."""
    p = subprocess.run(
        [sys.executable, "-m", "rotor_pendulum_ros", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check_rc is not None:
        assert p.returncode == check_rc, p.stderr
    return p


def read_bag(path):
    """Read a bag with the independent ``rosbags`` reader: {topic: [message, ...]}."""
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def short_bag(path, n=40):
    """A few rotor speeds and loads, one per input, with distinct stamps."""
    from rotor_pendulum_ros.io import cdr
    from rotor_pendulum_ros.io.bag import BagWriter

    with BagWriter(path, name="short") as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", offered("rotor_speed"))
        w.add_topic("/harmonic_load", "geometry_msgs/msg/WrenchStamped", offered("rotor_speed"))
        t = 1_000_000_000
        for k in range(n):
            t += 10_000_000
            W = 30.0 + 0.2 * k
            w.write("/rotor_speed", cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [W]), t)
            if k % 4 == 1:
                t += 1
                w.write(
                    "/harmonic_load",
                    cdr.encode_wrench_stamped(t, "", (0.0, 100.0 * k, 2000.0), (10.0, 0.0, 0.0)),
                    t,
                )
    return path


def uniform_blade(
    L=5.0, m=10.0, ei1=1e5, ei2=3e6, gj=5e4, mk1=0.05, mk2=0.15, e=0.0, twist=0.0, collective=0.0
):
    """A uniform blade of the closed-form cases (one segment, optional twist)."""
    return Blade(
        span=L,
        hub_offset=0.0,
        stations=[0.0, L],
        mass=m,
        ei_flap=ei1,
        ei_chord=ei2,
        gj=gj,
        mk1_sq=mk1,
        mk2_sq=mk2,
        cg_offset=e,
        pretwist=[0.0, twist],
        collective=collective,
    )


def time_domain_hub(roots, blades, e, orders_out, samples=256):
    """The hub loads by summing the blades in time: blade m at psi_m = psi + 2 pi m / N_b
    carries Re(A_k e^{i k psi_m}) of each order; its root force (0, v_y, v_z) and moment
    (m_x, -m_y, m_z) in (e_r, e_t, e_z), plus (e e_r) x force, rotated into the hub frame
    (x aft, y starboard, z up); the sum's n/rev coefficient C of Re(C e^{i n psi}) (n = 0:
    the mean)."""
    psi = 2 * np.pi * np.arange(samples) / samples
    F = np.zeros((samples, 3))
    M = np.zeros((samples, 3))
    for m in range(blades):
        pm = psi + 2 * np.pi * m / blades
        sig = {
            k: sum(np.real(r[k] * np.exp(1j * o * pm)) for o, r in roots.items()) for k in NAMES
        }
        er = np.stack([np.cos(pm), np.sin(pm), 0 * pm], 1)
        et = np.stack([-np.sin(pm), np.cos(pm), 0 * pm], 1)
        ez = np.stack([0 * pm, 0 * pm, 1 + 0 * pm], 1)
        force = sig["v_y"][:, None] * et + sig["v_z"][:, None] * ez
        moment = sig["m_x"][:, None] * er - sig["m_y"][:, None] * et + sig["m_z"][:, None] * ez
        moment = moment + np.cross(e * er, force)
        F += force
        M += moment
    out = {}
    for n in orders_out:
        c = np.exp(-1j * n * psi)[:, None]
        w = (1.0 if n == 0 else 2.0) / samples  # n = 0: the mean, C = the steady load
        out[n] = (w * (F * c).sum(0), w * (M * c).sum(0))
    return out


_DOMAINS: dict = {}


def domain_id(offset=0):
    """A ROS_DOMAIN_ID (1-100) that no other process running these tests holds.

    Each id is reserved by an exclusive lock on a file in the temporary folder, held until
    this process ends, so that parallel test processes (pytest-xdist workers, two suites
    at once) never share a DDS domain; ``offset`` names further ids of one process (a test
    that needs its own).  The search starts at (pid + offset) mod 100.
    """
    if offset in _DOMAINS:
        return _DOMAINS[offset][0]
    held = {d for d, _ in _DOMAINS.values()}
    start = (os.getpid() + offset) % 100
    for k in range(100):
        d = 1 + (start + k) % 100
        if d in held:
            continue
        fh = open(os.path.join(tempfile.gettempdir(), f"rotor_pendulum_ros-domain-{d}.lock"), "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _DOMAINS[offset] = (d, fh)
        return d
    raise RuntimeError("all 100 ROS domain ids are held by other test processes")
