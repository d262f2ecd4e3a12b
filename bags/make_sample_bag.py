#!/usr/bin/env python3
"""Regenerate bags/sample_runup: a rotor run-up from rest to 360 rpm and a hold, 4/rev tip load.

    python bags/make_sample_bag.py [OUT_DIR]

rotor_speed (sensor_msgs/JointState, joint main_rotor) at 100 Hz: Omega(t) rises as
Omega_f (1 - cos(pi t / T))/2 over T = 20 s, then holds Omega_f = 37.699 rad/s for 10 s.
harmonic_load (geometry_msgs/WrenchStamped) at 20 Hz: the in-phase 4/rev tip load
l_z = 2224 N (Omega/Omega_f)^2, growing with dynamic pressure.  Deterministic: the same
bytes every run (fixed stamps from t = 1 s).
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rotor_pendulum_ros.io import cdr  # noqa: E402
from rotor_pendulum_ros.io.bag import BagWriter  # noqa: E402
from rotor_pendulum_ros.ros.qos import offered  # noqa: E402

OMEGA_F = 360.0 * 2.0 * math.pi / 60.0
T_RUNUP, T_HOLD = 20.0, 10.0
L_Z = 500.0 * 4.4482216152605
T0 = 1_000_000_000


def omega(t):
    return OMEGA_F * 0.5 * (1.0 - math.cos(math.pi * min(t, T_RUNUP) / T_RUNUP))


OWN = {"metadata.yaml", "sample_runup_0.mcap"}


def main(out):
    if os.path.isdir(out):  # replace only a bag this script wrote
        present = set(os.listdir(out))
        if present - OWN:
            sys.exit(f"{out} holds other files ({', '.join(sorted(present - OWN))}): not replaced")
        for f in present:
            os.remove(os.path.join(out, f))
        os.rmdir(out)
    with BagWriter(out, name="sample_runup", flush_period=None, chunk_size=32 * 1024) as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", offered("rotor_speed"))
        w.add_topic("/harmonic_load", "geometry_msgs/msg/WrenchStamped", offered("harmonic_load"))
        n = int((T_RUNUP + T_HOLD) * 100)
        for k in range(n + 1):
            t = k / 100.0
            ns = T0 + k * 10_000_000
            w.write(
                "/rotor_speed",
                cdr.encode_joint_state(ns, "", ["main_rotor"], [0.0], [omega(t)]),
                ns,
            )
            if k % 5 == 0:
                lz = L_Z * (omega(t) / OMEGA_F) ** 2
                w.write(
                    "/harmonic_load",
                    cdr.encode_wrench_stamped(ns + 1, "blade_root", (0.0, 0.0, lz)),
                    ns + 1,
                )
    return out


if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    print(main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "sample_runup")))
