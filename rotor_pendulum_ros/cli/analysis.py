"""``modes`` and ``fan``: natural frequencies, labels and pendulum angles at one rotor
speed, and their fan (Campbell) diagram over many."""

from __future__ import annotations

import math
import os
import sys

import numpy as np

from .common import (
    add_config,
    add_json,
    add_max_frequency,
    non_negative_float,
    parse_range,
    progress_printer,
    resolve_config,
    write_json,
)


def register(sub):
    """Add ``modes`` and ``fan`` to the sub-command parsers ``sub``."""
    m = sub.add_parser("modes", help="natural frequencies, labels and pendulum angles")
    add_config(m)
    m.add_argument("--rotor-speed", type=non_negative_float("--rotor-speed"), metavar="RAD_S")
    add_max_frequency(m)
    add_json(m)
    m.set_defaults(func=cmd_modes)
    f = sub.add_parser("fan", help="fan (Campbell) diagram over rotor speed")
    add_config(f)
    f.add_argument(
        "--speeds", required=True, metavar="START:STOP:COUNT", help="rotor speeds [rad/s]"
    )
    add_max_frequency(f)
    f.add_argument("--plot", metavar="PNG")
    add_json(f)
    f.set_defaults(func=cmd_fan)


def _deg(z):
    return float(np.degrees(z.real))


def modes_json(res):
    out = {
        "rotor_speed_rad_s": res.rotor_speed,
        "max_frequency_rad_s": res.max_frequency,
        "modes": [],
        "pendulum_frequencies_rad_s": {},
    }
    for m in res.modes:
        angles = {}
        for name, vals in m.pendulum_angles.items():
            if not vals:
                continue
            angles[name] = {
                "theta1": _deg(vals.get("theta1", 0j)),
                "theta2": _deg(vals.get("theta2", 0j)),
            }
        out["modes"].append(
            {
                "frequency_rad_s": m.frequency,
                "label": m.label,
                "pendulum_mode": m.pendulum_mode,
                "pendulum_angles_deg": angles,
                "frequency_imag_rad_s": m.frequency_imag,
                "damping_ratio": m.damping_ratio,
                "energy_shares": m.energy_shares,
            }
        )
    out["pendulum_frequencies_rad_s"] = {k: dict(v) for k, v in res.pendulum_frequencies.items()}
    return out


def print_modes(res, config, stream=sys.stdout):
    W = res.rotor_speed
    stream.write(
        f"Natural frequencies below {res.max_frequency:g} rad/s at Omega = {W:.4f} rad/s "
        f"({W * 30 / math.pi:.1f} rpm) — {config.source}\n"
    )
    names = [
        n
        for n in (res.modes[0].pendulum_angles if res.modes else {})
        if res.modes[0].pendulum_angles[n]
    ]
    head = f"{'mode':>4} {'omega rad/s':>12} {'per rev':>8} {'label':>5} {'PM':>3}"
    for n in names:
        head += f" {n + ' th1 deg':>16} {n + ' th2 deg':>16}"
    stream.write(head + "\n")
    for i, m in enumerate(res.modes, 1):
        line = (
            f"{i:>4} {m.frequency:>12.3f} {m.frequency / W if W > 0 else float('nan'):>8.3f} "
            f"{m.label:>5} {'PM' if m.pendulum_mode else '':>3}"
        )
        for n in names:
            v = m.pendulum_angles[n]
            line += f" {_deg(v.get('theta1', 0j)):>16.3f} {_deg(v.get('theta2', 0j)):>16.3f}"
        stream.write(line + "\n")
    for n, p in res.pendulum_frequencies.items():
        p1 = "-" if p["omega_p1"] is None else f"{p['omega_p1']:.3f}"
        stream.write(
            f"uncoupled pendulum frequencies of {n} (eq. 8): omega_p1 = {p1}, "
            f"omega_p2 = {p['omega_p2']:.3f} rad/s\n"
        )
    stream.write("Angles: modes scaled to unit generalised mass (1 kg m^2); see docs/cli.md.\n")


def cmd_modes(args):
    """``modes``: the natural frequencies at one rotor speed."""
    from ..core import system_for
    from ..core.modes import modal_analysis

    cfg = resolve_config(args.config, args.node)
    W = cfg.rotor_speed if args.rotor_speed is None else args.rotor_speed
    top = cfg.max_frequency if args.max_frequency is None else args.max_frequency
    system = system_for(cfg, W, top)
    res = modal_analysis(system, top)
    if args.json:
        write_json(modes_json(res))
    else:
        print_modes(res, cfg)
    return 0


def cmd_fan(args):
    """``fan``: the natural frequencies over a range of rotor speeds."""
    from ..core.fan import fan_diagram

    cfg = resolve_config(args.config, args.node)
    speeds = parse_range(args.speeds)
    top = cfg.max_frequency if args.max_frequency is None else args.max_frequency
    progress = progress_printer(not args.json and sys.stderr.isatty(), "fan")
    fan = fan_diagram(cfg.blade, cfg.absorbers, speeds, top, progress=progress)
    if args.plot:
        from ..plots import fan_plot

        fan_plot(fan, args.plot, title=f"Fan diagram — {os.path.basename(str(cfg.source))}")
    if args.json:
        write_json(fan.as_dict())
    else:
        sys.stdout.write(
            f"Fan diagram, {speeds.size} rotor speeds, frequencies [rad/s] — {cfg.source}\n"
        )
        sys.stdout.write(
            f"{'Omega':>9}"
            + "".join(f" {lab + str(i + 1):>8}" for i, lab in enumerate(fan.labels))
            + "\n"
        )
        for j, W in enumerate(speeds):
            row = "".join(
                f" {f[j]:>8.2f}" if np.isfinite(f[j]) else f" {'-':>8}" for f in fan.frequencies
            )
            sys.stdout.write(f"{W:>9.3f}{row}\n")
        if args.plot:
            sys.stdout.write(f"plot written to {args.plot}\n")
    return 0
