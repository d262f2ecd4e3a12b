"""Command line: ``rotor-pendulum`` (also ``python -m rotor_pendulum_ros``).

Sub-commands::

    rotor-pendulum modes [CONFIG] [--rotor-speed RAD_S] [--max-frequency RAD_S] [--json]
    rotor-pendulum fan [CONFIG] --speeds START:STOP:COUNT [--max-frequency RAD_S]
                       [--plot PNG] [--json]
    rotor-pendulum response [CONFIG] [--frequency RAD_S | --harmonic N |
                            --frequencies START:STOP:COUNT] [--plot PNG] [--json]
    rotor-pendulum tune [CONFIG] --absorber NAME [--station MIN:MAX] [--length MIN:MAX]
                        [--mass MIN:MAX] [--write-config OUT.yaml] [--json]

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

from .blas import single_threaded

single_threaded()  # before numpy loads (see rotor_pendulum_ros.blas)

# the rest after it (E402)
import numpy as np  # noqa: E402

from .config import config_from_parameters, default_config, load_config  # noqa: E402
from .core import ConfigError, RotorPendulumError, system_for  # noqa: E402
from .core.fan import fan_diagram  # noqa: E402
from .core.modes import modal_analysis  # noqa: E402

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def resolve_config(name, node=None):
    """A config path, a shipped case name, or None for the embedded default; a file's
    sections are those that apply to the node ``node`` (default
    /rotor_vibration_estimator), as the node itself would take them."""
    if name is None:
        return default_config()
    if os.path.exists(name):
        return load_config(name, node)
    from .config import paper, flat_parameters

    cases = paper.cases()
    if name in cases:
        return config_from_parameters(flat_parameters(cases[name]), source=f"<shipped {name}>")
    raise ConfigError(
        "config",
        name,
        "is neither a readable file nor a shipped case " f"({', '.join(sorted(cases))})",
    )


def warn(message):
    """One warning line on stderr (the exit status is unchanged)."""
    sys.stderr.write(f"rotor-pendulum: warning: {message}\n")


def _float_arg(key, strict):
    """argparse type: a finite number > 0 (``strict``) or >= 0, with a one-line error."""

    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{key}: {text!r} is invalid: must be a number"
            ) from None
        if not math.isfinite(v) or v < 0.0 or (strict and v == 0.0):
            rule = "> 0" if strict else ">= 0"
            raise argparse.ArgumentTypeError(
                f"{key}: {text!r} is invalid: must be a finite number {rule}"
            )
        return v

    return conv


def _positive_float(key):
    return _float_arg(key, strict=True)


def _positive_int(key):
    """argparse type: an integer >= 1, with a one-line error."""

    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{key}: {text!r} is invalid: must be an integer >= 1"
            ) from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{key}: {text!r} is invalid: must be >= 1")
        return v

    return conv


def _non_negative_float(key):
    return _float_arg(key, strict=False)


def parse_range(text, key="--speeds", min_count=1, allow_zero_start=True):
    """START:STOP:COUNT -> numpy array (inclusive, like numpy.linspace)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ConfigError(key, text, "must be START:STOP:COUNT")
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError:
        raise ConfigError(
            key, text, "must be START:STOP:COUNT with numbers and an integer count"
        ) from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ConfigError(key, text, "START and STOP must be finite")
    if start < 0.0 or (start == 0.0 and not allow_zero_start):
        raise ConfigError(
            key, text, "START must be >= 0" if allow_zero_start else "START must be > 0"
        )
    if stop < start:
        raise ConfigError(key, text, "STOP must be >= START")
    if count < min_count:
        raise ConfigError(key, text, f"COUNT must be >= {min_count}")
    return np.linspace(start, stop, count)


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
    cfg = resolve_config(args.config, args.node)
    W = cfg.rotor_speed if args.rotor_speed is None else args.rotor_speed
    top = cfg.max_frequency if args.max_frequency is None else args.max_frequency
    system = system_for(cfg, W, top)
    res = modal_analysis(system, top)
    if args.json:
        json.dump(modes_json(res), sys.stdout)
        sys.stdout.write("\n")
    else:
        print_modes(res, cfg)
    return 0


def cmd_fan(args):
    cfg = resolve_config(args.config, args.node)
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


def _pair(z):
    z = complex(z)
    return [z.real, z.imag]


def response_json(res, absorbers):
    out = {"rotor_speed_rad_s": res.rotor_speed, "results": []}
    kinds = {a.name: a.kind for a in absorbers}
    for i in range(res.frequencies.size):
        r = res.at(i)
        angles = {}
        for name, vals in r["pendulum_angles"].items():
            if kinds.get(name) == "mass":
                continue
            angles[name] = {
                "theta1": _pair(vals.get("theta1", 0j) * (180.0 / math.pi)),
                "theta2": _pair(vals.get("theta2", 0j) * (180.0 / math.pi)),
            }
        out["results"].append(
            {
                "frequency_rad_s": r["frequency_rad_s"],
                "root_loads": {k: _pair(v) for k, v in r["root_loads"].items()},
                "pendulum_angles_deg": angles,
                "constrained": r["constrained"],
                "nearest_mode": r["nearest_mode"],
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


def _warn_resonant(res, margin):
    near = res.resonant()
    if len(near) > 5:
        warn(
            f"{len(near)} of {res.frequencies.size} frequencies are within the resonance margin "
            "of a natural frequency; the first three:"
        )
    for i in near[:3] if len(near) > 5 else near:
        n = res.nearest_mode[i]
        why = (
            "the undamped response there is unbounded: these numbers are round-off, not a "
            "prediction"
            if n["margin"] < 1e-6
            else "the undamped response there hangs on damping the model leaves out"
        )
        warn(
            f"response at {res.frequencies[i]:.6g} rad/s is {100 * n['margin']:.3g} % from "
            "natural frequency "
            f"{n['frequency_rad_s']:.6g} rad/s (mode {n['mode']}, {n['label']}), within the "
            "resonance margin "
            f"{100 * margin if margin is not None else 5:.3g} "
            f"%: {why}"
        )


def cmd_response(args):
    from .core.response import response_by_order, response_for, ROOT_LOADS

    cfg = resolve_config(args.config, args.node)
    if cfg.loads.empty:
        raise ConfigError("loads.names", [], "the config has no load case (see the README)")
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
        _warn_resonant(res, args.resonance_margin)
    if args.plot:
        from dataclasses import replace as _replace
        from .plots import response_plot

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
            part = response_json(res, cfg.absorbers)
            if args.along_span:
                from .core.field import STATE_NAMES

                for i, r in enumerate(part["results"]):
                    r["along_span"] = {
                        "x_m": [float(x) for x in res.x],
                        "states": {
                            nm: [_pair(v) for v in res.states[i][:, j]]
                            for j, nm in enumerate(STATE_NAMES)
                        },
                    }
            for r in part["results"]:
                r["harmonic"] = order
            if out is None:
                out = part
            else:
                out["results"].extend(part["results"])
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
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
    from .core.hub import hub_harmonics
    from .core.response import response_by_order

    cfg = resolve_config(args.config, args.node)
    if cfg.loads.empty:
        raise ConfigError("loads.names", [], "the config has no load case (see the README)")
    if cfg.frequency > 0.0:
        raise ConfigError(
            "excitation.frequency",
            cfg.frequency,
            "hub loads need harmonic loads (excitation.frequency = 0): a fixed frequency "
            "has no blade-passage order",
        )
    runs = response_by_order(cfg, resonance_margin=args.resonance_margin)
    for _, res in runs:
        _warn_resonant(res, args.resonance_margin)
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
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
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


def _bounds(text, key):
    if text is None:
        return None
    parts = text.split(":")
    if len(parts) != 2:
        raise ConfigError(key, text, "must be MIN:MAX")
    try:
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(key, text, "must be MIN:MAX with numbers") from None


def cmd_tune(args):
    from .core.response import ROOT_LOADS
    from .core.tuning import tune_absorber

    cfg = resolve_config(args.config, args.node)
    res = tune_absorber(
        cfg,
        args.absorber,
        station=_bounds(args.station, "--station"),
        length=_bounds(args.length, "--length"),
        mass=_bounds(args.mass, "--mass"),
        objective=args.objective,
    )
    a, a0 = res.absorber, res.initial_absorber
    if args.write_config:
        write_tuned_config(cfg, args.config, res, args.write_config, args.node)
    if args.json:
        out = {
            "absorber": a.name,
            "frequency_rad_s": res.frequency,
            "rotor_speed_rad_s": res.rotor_speed,
            "tuned": {"station": a.station, "length": a.length, "mass": a.mass},
            "initial": {"station": a0.station, "length": a0.length, "mass": a0.mass},
            "objective": res.objective,
            "initial_objective": res.initial_objective,
            "objective_kind": res.objective_kind,
            "root_loads": {
                "bare": {k: _pair(v) for k, v in zip(ROOT_LOADS, res.bare)},
                "initial": {k: _pair(v) for k, v in zip(ROOT_LOADS, res.initial)},
                "tuned": {k: _pair(v) for k, v in zip(ROOT_LOADS, res.tuned)},
            },
            "reduction": dict(zip(ROOT_LOADS, map(float, res.reductions))),
            "pendulum_frequencies_rad_s": dict(
                zip(("omega_p1", "omega_p2"), res.pendulum_frequencies)
            ),
            "detuning_rad_s": dict(zip(("omega_p1", "omega_p2"), res.detuning)),
            "evaluations": res.evaluations,
            "seconds": res.seconds,
        }
        if res.hub is not None:
            comps = [f"{q}{ax}" for q in ("F", "M") for ax in "xyz"]
            out["hub"] = {
                "orders": res.hub["orders"],
                **{
                    which: {
                        f"{n}/rev": dict(zip(comps, (_pair(v) for v in vec[6 * i:6 * i + 6])))
                        for i, n in enumerate(res.hub["orders"])
                    }
                    for which, vec in ((w, res.hub[w]) for w in ("bare", "initial", "tuned"))
                },
            }
        if args.write_config:
            out["written"] = args.write_config
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    o = sys.stdout
    o.write(
        f"Tuning {a.name} ({a.kind}) at omega = {res.frequency:.4f} rad/s, Omega = "
        f"{res.rotor_speed:.4f} rad/s\n"
    )
    o.write(f"{'':>10} {'station m':>10} {'length m':>10} {'mass kg':>10} {'J':>8}\n")
    o.write(
        f"{'config':>10} {a0.station:>10.4f} {a0.length:>10.4f} {a0.mass:>10.4f} "
        f"{res.initial_objective:>8.4f}\n"
    )
    o.write(
        f"{'tuned':>10} {a.station:>10.4f} {a.length:>10.4f} {a.mass:>10.4f} "
        f"{res.objective:>8.4f}\n"
    )
    o.write(
        "J = weighted norm of the root forces relative to the blade without the absorber (1 = "
        "no change)\n"
    )
    o.write(
        f"{'root load':>10} {'|bare|':>10} {'|config|':>10} {'|tuned|':>10} {'reduction':>10}\n"
    )
    for k, b, i, t, r in zip(ROOT_LOADS, res.bare, res.initial, res.tuned, res.reductions):
        o.write(f"{k:>10} {abs(b):>10.2f} {abs(i):>10.2f} {abs(t):>10.2f} {100 * r:>9.1f}%\n")
    for nm, p, d in zip(("omega_p1", "omega_p2"), res.pendulum_frequencies, res.detuning):
        if p is not None:
            o.write(f"{nm} = {p:.3f} rad/s (excitation minus {nm}: {d:+.3f} rad/s)\n")
    o.write(f"{res.evaluations} evaluations in {res.seconds:.2f} s\n")
    if args.write_config:
        o.write(f"tuned config written to {args.write_config}\n")
    return 0


def write_tuned_config(cfg, source, res, out_path, args_node=None):
    """Copy the config's parameters with the tuned absorber into a new params file."""
    import yaml
    from .config import load_parameters
    from .config import paper, flat_parameters

    if source is None:
        params = flat_parameters(paper.cases()[paper.DEFAULT_CASE])
    elif os.path.exists(source):
        params = load_parameters(source, args_node)
    else:
        params = flat_parameters(paper.cases()[source])
    a = res.absorber
    base = f"absorbers.{a.name}"
    params[f"{base}.station"] = a.station
    params[f"{base}.mass"] = a.mass
    if a.kind != "mass":
        params[f"{base}.length"] = a.length
    nested = {}
    for key, val in params.items():
        d = nested
        parts = key.split(".")
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = val.tolist() if hasattr(val, "tolist") else val
    try:
        with open(out_path, "w", encoding="utf-8") as fh:
            fh.write(
                f"# tuned by rotor-pendulum tune --absorber {a.name}: J "
                f"{res.initial_objective:.4f} -> "
                f"{res.objective:.4f}\n"
            )
            yaml.safe_dump(
                {"/**": {"ros__parameters": nested}}, fh, sort_keys=False, default_flow_style=None
            )
    except OSError as exc:
        raise ConfigError(
            "--write-config", out_path, f"cannot be written ({exc.strerror})"
        ) from None


def _topic_map(items):
    """{input role: topic} of ``--topics ROLE=TOPIC ...`` (roles: ``contract.parse_role``)."""
    from .contract import ROLE_RULE, parse_role

    out = {}
    for it in items or []:
        role, sep, topic = it.partition("=")
        if not sep or parse_role(role) is None or not topic:
            raise ConfigError("--topics", it, ROLE_RULE)
        out[role] = topic
    return out


def _harmonic_orders(text, config_path, node):
    """The replay's further blade orders: ``--harmonic-orders`` (comma-separated), else
    the config file's node parameter ``harmonic_orders``, else none."""
    if text is not None:
        try:
            return tuple(int(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise ConfigError(
                "--harmonic-orders", text, "must be comma-separated integers, e.g. 3,5"
            ) from None
    if config_path and os.path.exists(config_path):
        from .config import load_parameters

        return tuple(load_parameters(config_path, node).get("harmonic_orders") or ())
    return ()


def _replay_estimator(args):
    """The estimator replay and campaign run: the config's, with the node's default
    settings and the further orders of ``--harmonic-orders`` (or the file's)."""
    from .core.estimator import (
        Estimator,
        Settings,
        default_load_station,
        default_max_rotor_speed,
    )

    cfg = resolve_config(args.config, args.node)
    orders = _harmonic_orders(args.harmonic_orders, args.config, args.node)
    return Estimator(
        cfg,
        Settings(
            default_load_station(cfg), max_rotor_speed=default_max_rotor_speed(cfg), orders=orders
        ),
    )


def cmd_replay(args):
    from .replay import print_summary, replay

    est = _replay_estimator(args)
    summary = replay(
        args.input,
        est,
        args.out,
        topics=_topic_map(args.topics),
        joint=args.joint,
        progress=(not args.json) and sys.stderr.isatty(),
        plots=not args.no_plots,
        modes_tolerance=args.modes_tolerance,
        force=args.force,
    )
    if args.json:
        json.dump(summary.as_dict(), sys.stdout)
        sys.stdout.write("\n")
    else:
        print_summary(summary)
    return 0


def compare_live_and_replay(live_bag, replay_bag, rtol=1e-6):
    """Live node outputs against the replay's, matched by stamp (the newest input's).

    Returns (matched, total, agreeing): a live output agrees when it equals the replay
    output of the same stamp to ``rtol``.  Where the two input topics interleave
    differently over DDS than in the bag (a load overtaking a rotor speed), the node has
    computed on another pair of inputs than the replay for that stamp; those do not agree.
    """
    from .io.bag import BagReader
    from .io.cdr import decode_wrench_stamped

    def table(path):
        out = {}
        with BagReader(path, {"root_loads/real"}) as reader:
            for m in reader.messages():
                d = decode_wrench_stamped(m.data)
                out[d["stamp"]] = d["force"] + d["torque"]
        return out

    a, b = table(live_bag), table(replay_bag)
    n = agree = 0
    for st, va in a.items():
        vb = b.get(st)
        if vb is None:
            continue
        n += 1
        scale = max(max(abs(x) for x in vb), 1e-9)
        if max(abs(x - y) for x, y in zip(va, vb)) <= rtol * scale:
            agree += 1
    return n, len(a), agree


def _measured_file(path):
    """The measurements of ``identify --measured FILE`` (one line naming the field on a
    broken rule)."""
    from .core.estimator import check_rotor_speed
    from .core.errors import InputError

    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise ConfigError("--measured", path, f"cannot be read ({exc.strerror})") from None
    except ValueError as exc:
        raise ConfigError("--measured", path, f"is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError("--measured", path, "must hold a JSON object")
    try:
        W = check_rotor_speed(data.get("rotor_speed_rad_s"))
    except InputError as exc:
        raise ConfigError("rotor_speed_rad_s", data.get("rotor_speed_rad_s"), exc.rule) from None
    if ("frequency_rad_s" in data) == ("harmonic" in data):
        raise ConfigError("frequency_rad_s", data.get("frequency_rad_s"),
                          "give exactly one of frequency_rad_s and harmonic")
    harmonic = data.get("harmonic")
    if harmonic is not None:
        if isinstance(harmonic, bool) or not isinstance(harmonic, int) or not 1 <= harmonic <= 64:
            raise ConfigError("harmonic", harmonic, "must be an integer 1 <= x <= 64")
        om = harmonic * W
    else:
        om = data["frequency_rad_s"]
        if isinstance(om, bool) or not isinstance(om, (int, float)) or not (
            math.isfinite(om) and om > 0
        ):
            raise ConfigError("frequency_rad_s", om, "must be a finite number > 0")
    if om <= 0.0:
        raise ConfigError("rotor_speed_rad_s", W, "must be > 0 with a harmonic")
    loads = data.get("root_loads")
    if not isinstance(loads, dict) or not loads:
        raise ConfigError("root_loads", loads, "must map root loads to [re, im]")
    measured = {}
    for k, v in loads.items():
        if not (isinstance(v, list) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
        )):
            raise ConfigError(f"root_loads.{k}", v, "must be [re, im]")
        measured[k] = complex(v[0], v[1])
    sigma = data.get("sigma")
    if not isinstance(sigma, dict):
        raise ConfigError("sigma", sigma, "must map each measured root load to s > 0")
    return W, float(om), harmonic, measured, sigma


def cmd_identify(args):
    """The harmonic load from measured root loads (``core.identify``)."""
    from .core import BladeSystem
    from .core.identify import identify

    cfg = resolve_config(args.config, args.node)
    W, om, harmonic, measured, sigma = _measured_file(args.measured)
    unknowns = tuple(u.strip() for u in args.unknowns.split(",") if u.strip())
    station = cfg.blade.span if args.station is None else args.station
    if not 0.0 <= station <= cfg.blade.span:
        raise ConfigError(
            "--station", station, f"must be 0 <= x <= blade.span = {cfg.blade.span:g}"
        )
    system = BladeSystem(cfg.blade, cfg.absorbers, W, cfg.max_frequency, extra_stations=[station])
    res = identify(system, om, measured, sigma, unknowns=unknowns, station=station)
    out = {"rotor_speed_rad_s": W, "frequency_rad_s": om, "station_m": station, **res.as_dict()}
    if harmonic is not None:
        from .core.hub import hub_harmonics

        harm = hub_harmonics(
            {harmonic: res.predicted["root_loads"]}, cfg.blades, cfg.blade.hub_offset, W
        )
        out["predicted"]["hub"] = {
            "blades": cfg.blades,
            "harmonics": [h.as_dict() for h in harm],
        }
    if args.json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    o = sys.stdout
    o.write(
        f"identified at Omega = {W:.4f} rad/s, omega = {om:.4f} rad/s, station {station:g} m "
        f"({cfg.source})\n"
    )
    for u in res.unknowns:
        v, (sr, si) = res.estimate[u], res.std[u]
        unit = "N m" if u == "q" else "N"
        o.write(f"  {u:<4} {v.real:12.4f} {v.imag:+12.4f}i {unit}  (std {sr:.3g}, {si:.3g})\n")
    verdict = "consistent" if res.consistent else "INCONSISTENT with the model"
    o.write(f"  chi2 {res.chi2:.4g} on {res.dof} dof, p = {res.p_value:.4g}: {verdict}\n")
    return 0


def cmd_campaign(args):
    """Replay many bags on Dask distributed (``campaign``)."""
    from .campaign import run_campaign

    if args.workers is not None and args.scheduler:
        raise ConfigError("--workers", args.workers, "and --scheduler exclude each other")
    est = _replay_estimator(args)  # the config's and the settings' rules, here, once
    res = run_campaign(
        args.inputs,
        est.config,
        est.settings,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        force=args.force,
        progress=(not args.json) and sys.stderr.isatty(),
        report=not args.no_report,
    )
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
        return 0
    o = sys.stdout
    e = res["engine"]
    o.write(
        f"campaign of {len(res['bags'])} bags on {e['name']} ({e['workers']} workers, "
        f"scheduler {e['scheduler']}) -> {args.out}\n"
    )
    for r in res["bags"]:
        state = (
            "skipped (done)"
            if r.get("skipped")
            else (f"ERROR {r['error']}" if r.get("error") else f"{r['computed']} computed")
        )
        o.write(f"  {r['name']}: {state} ({r.get('seconds', 0.0):.1f} s)\n")
    o.write(
        f"  {res['outputs']} outputs in {res['outputs_parquet']}; {res['failed']} failed; "
        f"{res['messages']} messages in {res['seconds']:.1f} s "
        f"({res['messages_per_s']:.0f} msgs/s)\n"
    )
    if res.get("report"):
        o.write(f"  report: {res['report']['markdown']}\n")
    return 0


def cmd_demo(args):
    from .core.estimator import Estimator
    from .replay import print_summary, replay
    from .ros.demo import run_demo
    from .share import share_path

    bag = args.bag or share_path("bags", "sample_runup")
    live, rc, counts = run_demo(
        bag, args.out, rate=args.rate, config=args.config, force=args.force
    )
    cfg = resolve_config(args.config, args.node)
    summary = replay(
        bag,
        Estimator(cfg),
        os.path.join(args.out, "replay"),
        progress=sys.stderr.isatty(),
        force=args.force,
    )
    print_summary(summary)
    n, total, agree = compare_live_and_replay(live, summary.files["bag"])
    sys.stdout.write(
        f"live node vs replay: {total} live outputs, {n} with a replay output of the same stamp, "
        f"{agree} of them equal to 1e-6 (the rest computed on another interleaving of the "
        f"two input topics)\n"
    )
    sys.stdout.write(
        f"results: live recording {live}; replay {os.path.join(args.out, 'replay')} "
        f"(replay.csv, root_loads.png, campbell.png, bag/)\n"
    )
    return 0 if rc == 0 else 1


def cmd_reindex(args):
    from .reindex import reindex

    rep = reindex(args.bag, force=args.force)
    if args.json:
        json.dump(rep, sys.stdout)
        sys.stdout.write("\n")
        return 0
    for f in rep["files"]:
        state = (
            "intact, kept as it is"
            if f["intact"]
            else f"recovered {f['messages']} message(s) into {f['written']}"
        )
        sys.stdout.write(f"{f['input']}: {state}\n")
    for w in rep["warnings"]:
        sys.stdout.write(f"  WARNING: {w}\n")
    sys.stdout.write(f"metadata: {rep['metadata']} ({rep['messages']} messages)\n")
    return 0


def cmd_report(args):
    from .report import write_report

    cfg = resolve_config(args.config, args.node)
    files = write_report(cfg, args.out, source=os.path.basename(str(cfg.source)))
    if args.json:
        json.dump(files, sys.stdout)
        sys.stdout.write("\n")
    else:
        for k, v in files.items():
            sys.stdout.write(f"{k}: {v}\n")
    return 0


def build_parser():
    p = _Parser(
        prog="rotor-pendulum",
        description="Rotor blades with pendulum absorbers "
        "(Murthy & Hammond 1981): natural modes, fan diagrams, forced response.",
    )
    p.add_argument(
        "--node",
        default=None,
        metavar="NAME",
        help="read a params file's sections for this node (fully qualified name; default "
        "/rotor_vibration_estimator), as rclpy would",
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    m = sub.add_parser("modes", help="natural frequencies, labels and pendulum angles")
    m.add_argument("config", nargs="?", help="ROS 2 parameters YAML or a shipped case name")
    m.add_argument("--rotor-speed", type=_non_negative_float("--rotor-speed"), metavar="RAD_S")
    m.add_argument("--max-frequency", type=_positive_float("--max-frequency"), metavar="RAD_S")
    m.add_argument("--json", action="store_true", help="one JSON object on stdout")
    m.set_defaults(func=cmd_modes)
    f = sub.add_parser("fan", help="fan (Campbell) diagram over rotor speed")
    f.add_argument("config", nargs="?")
    f.add_argument(
        "--speeds", required=True, metavar="START:STOP:COUNT", help="rotor speeds [rad/s]"
    )
    f.add_argument("--max-frequency", type=_positive_float("--max-frequency"), metavar="RAD_S")
    f.add_argument("--plot", metavar="PNG")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_fan)
    r = sub.add_parser("response", help="forced harmonic response: root loads and pendulum angles")
    r.add_argument("config", nargs="?")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--frequency", type=_positive_float("--frequency"), metavar="RAD_S")
    g.add_argument(
        "--harmonic", type=_positive_float("--harmonic"), metavar="N", help="omega = N Omega"
    )
    g.add_argument("--frequencies", metavar="START:STOP:COUNT", help="a sweep [rad/s]")
    r.add_argument("--plot", metavar="PNG")
    r.add_argument(
        "--along-span",
        action="store_true",
        help="with --json: the state (w, v, psi, nu, phi, m_x, m_z, m_y, -v_y, -v_z) along "
        "the span",
    )
    r.add_argument("--json", action="store_true")
    r.add_argument(
        "--resonance-margin",
        type=_float_arg("--resonance-margin", False),
        metavar="FRACTION",
        help="warn when an excitation is within this fraction of a natural frequency "
        "(default: the node's resonance_margin, 0.05)",
    )
    r.set_defaults(func=cmd_response)
    hb = sub.add_parser("hub", help="fixed-frame hub loads of rotor.blades blades (orders p N_b)")
    hb.add_argument("config", nargs="?")
    hb.add_argument("--json", action="store_true")
    hb.add_argument(
        "--resonance-margin",
        type=_float_arg("--resonance-margin", False),
        metavar="FRACTION",
        help="warn when an excitation is within this fraction of a natural frequency",
    )
    hb.set_defaults(func=cmd_hub)
    t = sub.add_parser(
        "tune", help="tune an absorber's station, length and mass for the load case"
    )
    t.add_argument("config", nargs="?")
    t.add_argument("--absorber", required=True, metavar="NAME")
    t.add_argument("--station", metavar="MIN:MAX", help="station bounds [m]")
    t.add_argument("--length", metavar="MIN:MAX", help="length bounds [m]")
    t.add_argument("--mass", metavar="MIN:MAX", help="mass bounds [kg]")
    t.add_argument("--write-config", metavar="OUT.yaml")
    t.add_argument(
        "--objective",
        choices=("root", "hub"),
        default="root",
        help="minimise the root forces (default) or the hub loads of rotor.blades blades",
    )
    t.add_argument("--json", action="store_true")
    t.set_defaults(func=cmd_tune)
    ip = sub.add_parser(
        "identify", help="the harmonic load from measured root loads (virtual sensing)"
    )
    ip.add_argument("config", nargs="?", help="ROS 2 parameters YAML or a shipped case name")
    ip.add_argument("--measured", required=True, metavar="FILE.json")
    ip.add_argument("--unknowns", default="q,l_y,l_z", help="load components to identify")
    ip.add_argument("--station", type=_non_negative_float("--station"), help="load station [m]")
    ip.add_argument("--json", action="store_true")
    ip.set_defaults(func=cmd_identify)
    cp = sub.add_parser(
        "campaign", help="replay many bags on Dask distributed: one table and one report"
    )
    cp.add_argument(
        "inputs", nargs="+", metavar="BAG", help="bag folders, .mcap files, folders of bags"
    )
    cp.add_argument("--config", help="config (default: the embedded Table 2 spherical case)")
    cp.add_argument("--out", required=True, metavar="DIR")
    cp.add_argument(
        "--workers",
        type=_positive_int("--workers"),
        help="start a LocalCluster of N worker processes (default: the machine's cores)",
    )
    cp.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler")
    cp.add_argument("--harmonic-orders", metavar="K,K", help="further blade orders, as for replay")
    cp.add_argument(
        "--force", action="store_true", help="redo bags done before (their outputs replaced)"
    )
    cp.add_argument("--no-report", action="store_true", help="no plots and no campaign.md")
    cp.add_argument("--json", action="store_true")
    cp.set_defaults(func=cmd_campaign)
    rp = sub.add_parser(
        "replay", help="run a bag through the estimator: outputs bag, CSV, plots, summary"
    )
    rp.add_argument("input", metavar="IN", help="rosbag2 folder (metadata.yaml) or a bare .mcap")
    rp.add_argument("--config", help="config (default: the embedded Table 2 spherical case)")
    rp.add_argument("--out", required=True, metavar="OUTDIR")
    rp.add_argument(
        "--topics",
        nargs="*",
        metavar="ROLE=TOPIC",
        help="input topics, e.g. rotor_speed=/heli/rotor harmonic_load=/heli/load",
    )
    rp.add_argument("--joint", default="main_rotor", help="JointState joint carrying Omega")
    rp.add_argument(
        "--harmonic-orders",
        metavar="K,K",
        help="further blade orders, as the node's harmonic_orders (their loads on "
        "harmonic_load/order_<k>; default: the config file's harmonic_orders, else none)",
    )
    rp.add_argument("--no-plots", action="store_true")
    rp.add_argument(
        "--modes-tolerance",
        type=_positive_float("--modes-tolerance"),
        metavar="RAD_S",
        help="recompute natural frequencies after Omega moved this much (default: as the "
        "node, 0.5)",
    )
    rp.add_argument(
        "--force",
        action="store_true",
        help="replace replay's own earlier outputs in OUTDIR (never anything else)",
    )
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=cmd_replay)
    ri = sub.add_parser(
        "reindex", help="make a cut or damaged recording readable: finalised MCAP + metadata.yaml"
    )
    ri.add_argument("bag", metavar="BAG_DIR", help="rosbag2 folder (or one .mcap file)")
    ri.add_argument(
        "--force",
        action="store_true",
        help="write metadata.yaml even if one exists (the old one is kept as metadata.yaml.orig)",
    )
    ri.add_argument("--json", action="store_true")
    ri.set_defaults(func=cmd_reindex)
    d = sub.add_parser(
        "demo",
        help="the node on the default config, the sample bag played into it, recorded, replayed",
    )
    d.add_argument("--bag", help="input bag (default: the installed bags/sample_runup)")
    d.add_argument("--config", help="params file for the node (default: embedded)")
    d.add_argument("--rate", type=_positive_float("--rate"), default=4.0, help="playback speed-up")
    d.add_argument("--out", default="out/demo", metavar="DIR")
    d.add_argument(
        "--force", action="store_true", help="replace the demo's own earlier outputs in DIR"
    )
    d.set_defaults(func=cmd_demo)
    rep = sub.add_parser("report", help="paper reproduction tables (Markdown) and figures")
    rep.add_argument("config", nargs="?")
    rep.add_argument("--out", required=True, metavar="DIR")
    rep.add_argument("--json", action="store_true")
    rep.set_defaults(func=cmd_report)
    return p


#: How to install a module a command needs (the README's dependency table).
MODULE_HINTS = {
    "rclpy": (
        "a ROS 2 Jazzy: source /opt/ros/jazzy/setup.bash, or pip install -r "
        "requirements/ros-jazzy.txt"
    ),
    "sensor_msgs": "ros-jazzy-common-interfaces (apt or pip)",
    "geometry_msgs": "ros-jazzy-common-interfaces",
    "diagnostic_msgs": "ros-jazzy-common-interfaces",
    "rcl_interfaces": "ros-jazzy-rclpy",
    "mcap": "pip install 'mcap>=1.6,<2' (requirements/base.txt)",
    "rosbags": (
        "pip install 'rosbags>=0.10,<1' (requirements/base.txt; rosdep key " "python3-rosbags-pip)"
    ),
    "matplotlib": "pip install matplotlib or apt install python3-matplotlib",
    "scipy": "pip install scipy or apt install python3-scipy",
}


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except RotorPendulumError as exc:
        sys.stderr.write(f"rotor-pendulum: error: {exc}\n")
        return EXIT_BAD_INPUT
    except ModuleNotFoundError as exc:
        hint = MODULE_HINTS.get(
            (exc.name or "").split(".")[0], "see the README's dependency table"
        )
        sys.stderr.write(
            f"rotor-pendulum: error: {args.command} needs the Python module {exc.name!r}, "
            f"which is not installed ({hint})\n"
        )
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        return 1
    except KeyboardInterrupt:
        sys.stderr.write("rotor-pendulum: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
