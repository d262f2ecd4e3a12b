#!/usr/bin/env python3
"""Which detuning virtual sensing detects, against measurement noise.

    .venv/bin/python benchmarks/sensing_detuning.py [--seconds 8] [--rate 200] [--seeds 3]

The node's sensing chain without ROS (``core.sensing.VirtualSensor`` on the Table 2
spherical case, as ``test_identify.py`` drives it): root-load samples at ``rate`` Hz from
the forward model of the blade with its pendulum ``1 + d`` times as long as configured,
plus Gaussian noise of ``n`` times each root load's amplitude, demodulated over four
revolutions and identified once a revolution.  For each (d, n): the share of windows the
chi-square test flags (p < 0.01), and the median error of the identified l_z (the model
without the detuning, so a detuning it does not flag biases the load).  Prints a table.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import numpy as np  # noqa: E402


def run(d, noise, seconds, rate, seed):
    import dataclasses

    from rotor_pendulum_ros.config import load_config
    from rotor_pendulum_ros.core import BladeSystem
    from rotor_pendulum_ros.core.estimator import Estimator
    from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
    from rotor_pendulum_ros.core.response import forced_response
    from rotor_pendulum_ros.core.sensing import VirtualSensor

    cfg = load_config(os.path.join(os.path.dirname(HERE), "config", "paper_table2_spherical.yaml"))
    truth = {"q": 50.0 + 20j, "l_y": 300.0 - 100j, "l_z": 2000.0 + 500j}
    W, R = cfg.rotor_speed, cfg.blade.span
    ab = [dataclasses.replace(a, length=a.length * (1 + d)) for a in cfg.absorbers]
    s = BladeSystem(cfg.blade, ab, W, cfg.max_frequency, extra_stations=[R])
    r = forced_response(s, LoadCase([PointLoad(R, span=R, **truth)]), [4 * W])
    ph = {k: complex(v[0]) for k, v in r.root_loads.items()}
    sensor = VirtualSensor(Estimator(cfg))
    rng = np.random.default_rng(seed)
    t0, dt = 1_700_000_000_000_000_000, int(round(1e9 / rate))
    flagged, err = [], []
    for i in range(int(rate * seconds)):
        ns = t0 + i * dt
        psi = W * (ns - t0) * 1e-9
        if i % 2 == 0:
            sensor.on_rotor_speed(W, math.fmod(psi, 2 * math.pi), ns)
        root = {k: (v * np.exp(4j * psi)).real + noise * abs(v) * rng.standard_normal()
                for k, v in ph.items()}
        if sensor.on_measurement(ns, root):
            res = sensor.identify(ns).identification
            flagged.append(res.p_value < 0.01)
            err.append(abs(res.estimate["l_z"] - truth["l_z"]) / abs(truth["l_z"]))
    return float(np.mean(flagged)), float(np.median(err))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--seeds", type=int, default=3)
    a = ap.parse_args()
    detunings = (0.0, 0.01, 0.02, 0.05, 0.10)
    noises = (0.005, 0.01, 0.02, 0.05)
    print(f"share of windows flagged (p < 0.01) / median |l_z error| / |l_z|; "
          f"{a.seconds:g} s at {a.rate:g} Hz, {a.seeds} seeds")
    head = " ".join(f"{'noise ' + format(n, '.1%'):>20}" for n in noises)
    print(f"{'pendulum length':>16} {head}")
    for d in detunings:
        cells = []
        for n in noises:
            runs = [run(d, n, a.seconds, a.rate, seed) for seed in range(a.seeds)]
            f = np.mean([x[0] for x in runs])
            e = np.median([x[1] for x in runs])
            cells.append(f"{f:>8.0%} / {e:>8.2%}")
        print(f"{'+' + format(d, '.0%'):>16} " + " ".join(f"{c:>20}" for c in cells))


if __name__ == "__main__":
    main()
