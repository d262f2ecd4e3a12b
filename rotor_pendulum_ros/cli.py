"""Command line: ``rotor-pendulum`` (also ``python -m rotor_pendulum_ros``).

Sub-commands::

    rotor-pendulum modes [CONFIG] [--rotor-speed RAD_S] [--max-frequency RAD_S] [--json]
    rotor-pendulum fan [CONFIG] --speeds START:STOP:COUNT [--max-frequency RAD_S]
                       [--plot PNG] [--json]

CONFIG is a ROS 2 parameters YAML file, or the name of a shipped paper case
(``paper_table1_spherical``...); without it the embedded default (the paper's Table 2
blade with its spherical pendulum) is used.  Bad input: one line on stderr naming the key,
the value and the rule, exit status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from .core import ConfigError, RotorPendulumError, default_config, load_config, system_for
from .core.config import config_from_parameters
from .core.fan import fan_diagram
from .core.modes import modal_analysis

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def resolve_config(name):
    """A config path, a shipped case name, or None for the embedded default."""
    if name is None:
        return default_config()
    if os.path.exists(name):
        return load_config(name)
    from .core import paper, _flat
    cases = paper.cases()
    if name in cases:
        return config_from_parameters(_flat(cases[name]), source=f"<shipped {name}>")
    raise ConfigError("config", name, "is neither a readable file nor a shipped case "
                      f"({', '.join(sorted(cases))})")


def _positive_float(key):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{key}: {text!r} is invalid: must be a number") from None
        if not math.isfinite(v) or v <= 0.0:
            raise argparse.ArgumentTypeError(f"{key}: {text!r} is invalid: must be a finite number > 0")
        return v
    return conv


def _non_negative_float(key):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{key}: {text!r} is invalid: must be a number") from None
        if not math.isfinite(v) or v < 0.0:
            raise argparse.ArgumentTypeError(f"{key}: {text!r} is invalid: must be a finite number >= 0")
        return v
    return conv


def parse_range(text, key="--speeds", min_count=1, allow_zero_start=True):
    """START:STOP:COUNT -> numpy array (inclusive, like numpy.linspace)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ConfigError(key, text, "must be START:STOP:COUNT")
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError:
        raise ConfigError(key, text, "must be START:STOP:COUNT with numbers and an integer count") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ConfigError(key, text, "START and STOP must be finite")
    if start < 0.0 or (start == 0.0 and not allow_zero_start):
        raise ConfigError(key, text, "START must be >= 0" if allow_zero_start else "START must be > 0")
    if stop < start:
        raise ConfigError(key, text, "STOP must be >= START")
    if count < min_count:
        raise ConfigError(key, text, f"COUNT must be >= {min_count}")
    return np.linspace(start, stop, count)


def _deg(z):
    return float(np.degrees(z.real))


def modes_json(res):
    out = {"rotor_speed_rad_s": res.rotor_speed, "max_frequency_rad_s": res.max_frequency,
           "modes": [], "pendulum_frequencies_rad_s": {}}
    for m in res.modes:
        angles = {}
        for name, vals in m.pendulum_angles.items():
            if not vals:
                continue
            angles[name] = {"theta1": _deg(vals.get("theta1", 0j)),
                            "theta2": _deg(vals.get("theta2", 0j))}
        out["modes"].append({"frequency_rad_s": m.frequency, "label": m.label,
                             "pendulum_mode": m.pendulum_mode, "pendulum_angles_deg": angles,
                             "frequency_imag_rad_s": m.frequency_imag,
                             "energy_shares": m.energy_shares})
    out["pendulum_frequencies_rad_s"] = {k: dict(v) for k, v in res.pendulum_frequencies.items()}
    return out


def print_modes(res, config, stream=sys.stdout):
    W = res.rotor_speed
    stream.write(f"Natural frequencies below {res.max_frequency:g} rad/s at Omega = {W:.4f} rad/s "
                 f"({W * 30 / math.pi:.1f} rpm) — {config.source}\n")
    names = [n for n in (res.modes[0].pendulum_angles if res.modes else {})
             if res.modes[0].pendulum_angles[n]]
    head = f"{'mode':>4} {'omega rad/s':>12} {'per rev':>8} {'label':>5} {'PM':>3}"
    for n in names:
        head += f" {n + ' th1 deg':>16} {n + ' th2 deg':>16}"
    stream.write(head + "\n")
    for i, m in enumerate(res.modes, 1):
        line = f"{i:>4} {m.frequency:>12.3f} {m.frequency / W if W > 0 else float('nan'):>8.3f} " \
               f"{m.label:>5} {'PM' if m.pendulum_mode else '':>3}"
        for n in names:
            v = m.pendulum_angles[n]
            line += f" {_deg(v.get('theta1', 0j)):>16.3f} {_deg(v.get('theta2', 0j)):>16.3f}"
        stream.write(line + "\n")
    for n, p in res.pendulum_frequencies.items():
        p1 = "-" if p["omega_p1"] is None else f"{p['omega_p1']:.3f}"
        stream.write(f"uncoupled pendulum frequencies of {n} (eq. 8): omega_p1 = {p1}, "
                     f"omega_p2 = {p['omega_p2']:.3f} rad/s\n")
    stream.write("Angles: modes scaled to unit generalised mass (1 kg m^2); see README.\n")


def _progress_printer(enabled, what):
    if not enabled:
        return None
    start = time.monotonic()

    def show(done, total):
        frac = done / total
        bar = "#" * int(30 * frac)
        el = time.monotonic() - start
        eta = el / frac - el if frac > 0 else 0.0
        sys.stderr.write(f"\r{what} [{bar:<30}] {done}/{total} {el:5.1f}s eta {eta:5.1f}s")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def cmd_modes(args):
    cfg = resolve_config(args.config)
    W = cfg.rotor_speed if args.rotor_speed is None else args.rotor_speed
    top = cfg.max_frequency if args.max_frequency is None else args.max_frequency
    res = modal_analysis(system_for(cfg, W, top), top)
    if args.json:
        json.dump(modes_json(res), sys.stdout)
        sys.stdout.write("\n")
    else:
        print_modes(res, cfg)
    return 0


def cmd_fan(args):
    cfg = resolve_config(args.config)
    speeds = parse_range(args.speeds)
    top = cfg.max_frequency if args.max_frequency is None else args.max_frequency
    progress = _progress_printer(not args.json and sys.stderr.isatty(), "fan")
    fan = fan_diagram(cfg.blade, cfg.absorbers, speeds, top, progress=progress)
    if args.plot:
        from .plots import fan_plot
        fan_plot(fan, args.plot, title=f"Fan diagram — {os.path.basename(str(cfg.source))}")
    if args.json:
        json.dump(fan.as_dict(), sys.stdout)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(f"Fan diagram, {speeds.size} rotor speeds, frequencies [rad/s] — {cfg.source}\n")
        sys.stdout.write(f"{'Omega':>9}" + "".join(f" {lab + str(i + 1):>8}" for i, lab in
                                                  enumerate(fan.labels)) + "\n")
        for j, W in enumerate(speeds):
            row = "".join(f" {f[j]:>8.2f}" if np.isfinite(f[j]) else f" {'-':>8}" for f in fan.frequencies)
            sys.stdout.write(f"{W:>9.3f}{row}\n")
        if args.plot:
            sys.stdout.write(f"plot written to {args.plot}\n")
    return 0


def build_parser():
    p = _Parser(prog="rotor-pendulum", description="Rotor blades with pendulum absorbers "
                "(Murthy & Hammond 1981): natural modes, fan diagrams, forced response.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    m = sub.add_parser("modes", help="natural frequencies, labels and pendulum angles")
    m.add_argument("config", nargs="?", help="ROS 2 parameters YAML or a shipped case name")
    m.add_argument("--rotor-speed", type=_non_negative_float("--rotor-speed"), metavar="RAD_S")
    m.add_argument("--max-frequency", type=_positive_float("--max-frequency"), metavar="RAD_S")
    m.add_argument("--json", action="store_true", help="one JSON object on stdout")
    m.set_defaults(func=cmd_modes)
    f = sub.add_parser("fan", help="fan (Campbell) diagram over rotor speed")
    f.add_argument("config", nargs="?")
    f.add_argument("--speeds", required=True, metavar="START:STOP:COUNT", help="rotor speeds [rad/s]")
    f.add_argument("--max-frequency", type=_positive_float("--max-frequency"), metavar="RAD_S")
    f.add_argument("--plot", metavar="PNG")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_fan)
    return p


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except RotorPendulumError as exc:
        sys.stderr.write(f"rotor-pendulum: error: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("rotor-pendulum: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
