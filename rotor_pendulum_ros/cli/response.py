"""``response`` and ``hub``: the forced harmonic response (root loads, pendulum angles)
of a config's loads, and the fixed-frame hub loads of its rotor."""

from __future__ import annotations

import math
import os
import sys

import numpy as np

from ..core.errors import ConfigError
from .common import (
    add_config,
    add_json,
    add_resonance_margin,
    pair,
    parse_range,
    positive_float,
    resolve_config,
    warn,
    write_json,
)


def register(sub):
    """Add ``response`` and ``hub`` to the sub-command parsers ``sub``."""
    r = sub.add_parser("response", help="forced harmonic response: root loads and pendulum angles")
    add_config(r)
    g = r.add_mutually_exclusive_group()
    g.add_argument("--frequency", type=positive_float("--frequency"), metavar="RAD_S")
    g.add_argument(
        "--harmonic", type=positive_float("--harmonic"), metavar="N", help="omega = N Omega"
    )
    g.add_argument("--frequencies", metavar="START:STOP:COUNT", help="a sweep [rad/s]")
    r.add_argument("--plot", metavar="PNG")
    r.add_argument(
        "--along-span",
        action="store_true",
        help="with --json: the state (w, v, psi, nu, phi, m_x, m_z, m_y, -v_y, -v_z) along "
        "the span",
    )
    add_json(r)
    add_resonance_margin(r)
    r.set_defaults(func=cmd_response)
    hb = sub.add_parser("hub", help="fixed-frame hub loads of rotor.blades blades (orders p N_b)")
    add_config(hb)
    add_json(hb)
    add_resonance_margin(hb)
    hb.set_defaults(func=cmd_hub)


#: closer than this (relative) to an undamped natural frequency the response is unbounded
UNBOUNDED_MARGIN = 1e-6


def _damped(cfg):
    """The model has damping (a loss factor or a hinge damper): no response is unbounded."""
    return cfg.blade.damped or any(a.hinge_damping > 0.0 for a in cfg.absorbers)


def _unbounded(res, i, damped):
    n = res.nearest_mode[i] if res.nearest_mode else None
    return bool(not damped and n is not None and n["margin"] < UNBOUNDED_MARGIN)


def response_json(res, absorbers, damped=False):
    """The JSON of a response: per frequency the root loads, the angles, the flags and
    the nearest mode; ``unbounded`` where an undamped response sits on a natural frequency
    (its numbers are round-off there, not a prediction)."""
    out = {"rotor_speed_rad_s": res.rotor_speed, "results": []}
    kinds = {a.name: a.kind for a in absorbers}
    for i in range(res.frequencies.size):
        r = res.at(i)
        angles = {}
        for name, vals in r["pendulum_angles"].items():
            if kinds.get(name) == "mass":
                continue
            angles[name] = {
                "theta1": pair(vals.get("theta1", 0j) * (180.0 / math.pi)),
                "theta2": pair(vals.get("theta2", 0j) * (180.0 / math.pi)),
            }
        out["results"].append(
            {
                "frequency_rad_s": r["frequency_rad_s"],
                "root_loads": {k: pair(v) for k, v in r["root_loads"].items()},
                "pendulum_angles_deg": angles,
                "constrained": r["constrained"],
                "nearest_mode": r["nearest_mode"],
                "unbounded": _unbounded(res, i, damped),
            }
        )
    return out


def _frequencies(args, cfg):
    if args.frequencies:
        return parse_range(args.frequencies, "--frequencies", min_count=1, allow_zero_start=False)
    if args.frequency is not None:
        return np.array([args.frequency])
    if args.harmonic is not None:
        if cfg.rotor_speed <= 0.0:
            raise ConfigError("--harmonic", args.harmonic, "needs a rotor speed > 0")
        return np.array([args.harmonic * cfg.rotor_speed])
    w = cfg.excitation_frequency()
    if w <= 0.0:
        raise ConfigError("excitation.frequency", w, "the excitation frequency must be > 0 rad/s")
    return np.array([w])


def _warn_resonant(res, margin, damped=False):
    near = res.resonant()
    if len(near) > 5:
        warn(
            f"{len(near)} of {res.frequencies.size} frequencies are within the resonance margin "
            "of a natural frequency; the first three:"
        )
    for i in near[:3] if len(near) > 5 else near:
        n = res.nearest_mode[i]
        if damped:
            why = "the response there is set by the model's damping"
        elif n["margin"] < UNBOUNDED_MARGIN:
            why = ("the undamped response there is unbounded: these numbers are round-off, "
                   "not a prediction (JSON: unbounded)")
        else:
            why = "the undamped response there hangs on damping the model leaves out"
        warn(
            f"response at {res.frequencies[i]:.6g} rad/s is {100 * n['margin']:.3g} % from "
            "natural frequency "
            f"{n['frequency_rad_s']:.6g} rad/s (mode {n['mode']}, {n['label']}), within the "
            "resonance margin "
            f"{100 * margin if margin is not None else 5:.3g} "
            f"%: {why}"
        )


def cmd_response(args):
    from ..core.response import response_by_order, response_for, ROOT_LOADS

    cfg = resolve_config(args.config, args.node)
    if cfg.loads.empty:
        raise ConfigError("loads.names", [], "the config has no load case (see docs/cli.md)")
    if args.frequencies or args.frequency is not None or args.harmonic is not None:
        om = _frequencies(args, cfg)  # every load at these frequencies
        h = args.harmonic
        order = int(h) if h is not None and float(h).is_integer() else None
        runs = [
            (
                order,
                response_for(
                    cfg, om, along_span=args.along_span, resonance_margin=args.resonance_margin
                ),
            )
        ]
    else:  # the config's excitation: one result per harmonic order of its loads
        runs = response_by_order(
            cfg, along_span=args.along_span, resonance_margin=args.resonance_margin
        )
    for _, res in runs:
        _warn_resonant(res, args.resonance_margin, _damped(cfg))
    if args.plot:
        from dataclasses import replace as _replace
        from ..plots import response_plot

        for order, res in runs:
            path = args.plot
            if len(runs) > 1:
                stem, ext = os.path.splitext(args.plot)
                path = f"{stem}_{order}x{ext or '.png'}"
            sub = (
                cfg
                if order is None
                else _replace(cfg, loads=cfg.loads.of_order(order, cfg.harmonic))
            )
            bare = (
                response_for(_replace(sub, absorbers=[]), res.frequencies)
                if cfg.absorbers
                else None
            )
            response_plot(
                res,
                path,
                bare=bare,
                title=f"Root loads — {os.path.basename(str(cfg.source))}"
                + (f", {order}/rev" if order is not None and len(runs) > 1 else ""),
            )
    if args.json:
        out = None
        for order, res in runs:
            part = response_json(res, cfg.absorbers, _damped(cfg))
            if args.along_span:
                from ..core.field import STATE_NAMES

                for i, r in enumerate(part["results"]):
                    r["along_span"] = {
                        "x_m": [float(x) for x in res.x],
                        "states": {
                            nm: [pair(v) for v in res.states[i][:, j]]
                            for j, nm in enumerate(STATE_NAMES)
                        },
                    }
            for r in part["results"]:
                r["harmonic"] = order
            if out is None:
                out = part
            else:
                out["results"].extend(part["results"])
        write_json(out)
        return 0
    for order, res in runs:
        W = res.rotor_speed
        what = "" if order is None else f", the {order}/rev loads"
        sys.stdout.write(
            f"Root loads at Omega = {W:.4f} rad/s{what} — {cfg.source} (paper sign "
            "convention; N m for m_*, N for v_*)\n"
        )
        head = f"{'omega rad/s':>12} {'per rev':>7} " + " ".join(
            f"{k + ' re':>10} {k + ' im':>10}" for k in ROOT_LOADS
        )
        sys.stdout.write(head + "\n")
        for i, w in enumerate(res.frequencies):
            vals = " ".join(
                f"{res.root_loads[k][i].real:>10.2f} {res.root_loads[k][i].imag:>10.2f}"
                for k in ROOT_LOADS
            )
            flag = "  constrained (omega = omega_p)" if res.constrained[i] else ""
            per = w / W if W > 0 else float("nan")
            sys.stdout.write(f"{w:>12.4f} {per:>7.3f} {vals}{flag}\n")
        if res.frequencies.size == 1:
            for name, vals in res.pendulum_angles.items():
                for ang, v in vals.items():
                    sys.stdout.write(
                        f"{name} {ang}* = {abs(v[0]) * 180 / math.pi:.4f} deg, phase "
                        f"{math.degrees(math.atan2(v[0].imag, v[0].real)):.2f} deg\n"
                    )
    if args.plot:
        sys.stdout.write(f"plot written to {args.plot}\n")
    return 0


def cmd_hub(args):
    """Fixed-frame hub loads of the config's rotor (rotor.blades) at its rotor speed."""
    from ..core.hub import hub_harmonics
    from ..core.response import response_by_order

    cfg = resolve_config(args.config, args.node)
    if cfg.loads.empty:
        raise ConfigError("loads.names", [], "the config has no load case (see docs/cli.md)")
    if cfg.frequency > 0.0:
        raise ConfigError(
            "excitation.frequency",
            cfg.frequency,
            "hub loads need harmonic loads (excitation.frequency = 0): a fixed frequency "
            "has no blade-passage order",
        )
    runs = response_by_order(cfg, resonance_margin=args.resonance_margin)
    for _, res in runs:
        _warn_resonant(res, args.resonance_margin, _damped(cfg))
    roots = {order: {k: complex(v[0]) for k, v in res.root_loads.items()} for order, res in runs}
    harm = hub_harmonics(roots, cfg.blades, cfg.blade.hub_offset, cfg.rotor_speed)
    out = {
        "rotor_speed_rad_s": cfg.rotor_speed,
        "blades": cfg.blades,
        "blade_orders": [order for order, _ in runs],
        "frame": "hub: x aft, y starboard, z up; psi from aft, counter-clockwise from above",
        "harmonics": [h.as_dict() for h in harm],
    }
    if args.json:
        write_json(out)
        return 0
    sys.stdout.write(
        f"Hub loads of {cfg.blades} blades at Omega = {cfg.rotor_speed:.4f} rad/s from the "
        f"blade orders {out['blade_orders']} — {cfg.source} ({out['frame']}; N, N m; "
        "Re(C e^(i n psi)))\n"
    )
    if not harm:
        sys.stdout.write(f"none: no load order is within one of a multiple of {cfg.blades}\n")
    for h in harm:
        cells = " ".join(
            f"{lab}{ax} {v.real:>10.2f}{v.imag:+10.2f}i"
            for lab, vec in (("F", h.force), ("M", h.moment))
            for ax, v in zip("xyz", vec)
        )
        sys.stdout.write(f"{h.order:>3}/rev {h.frequency:>9.3f} rad/s  {cells}\n")
    return 0
