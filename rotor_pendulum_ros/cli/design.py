"""``tune`` and ``identify``: an absorber's station, length and mass tuned for the load
case, and the harmonic load identified from measured root loads."""

from __future__ import annotations

import json
import math
import os
import sys

from ..core.errors import ConfigError
from .common import add_config, add_json, non_negative_float, pair, resolve_config, write_json


#: tune_absorber's arguments -> the options that give them
TUNE_OPTIONS = {
    "objective": "--objective",
    "absorber": "--absorber",
    "station": "--station",
    "length": "--length",
    "mass": "--mass",
    "station/length/mass": "--station/--length/--mass",
}


def register(sub):
    """Add ``tune`` and ``identify`` to the sub-command parsers ``sub``."""
    t = sub.add_parser(
        "tune", help="tune an absorber's station, length and mass for the load case"
    )
    add_config(t)
    t.add_argument("--absorber", required=True, metavar="NAME")
    t.add_argument("--station", metavar="MIN:MAX", help="station bounds [m]")
    t.add_argument("--length", metavar="MIN:MAX", help="length bounds [m]")
    t.add_argument("--mass", metavar="MIN:MAX", help="mass bounds [kg]")
    t.add_argument("--write-config", metavar="OUT.yaml")
    t.add_argument(
        "--force", action="store_true",
        help="replace an OUT.yaml that tune wrote itself (never another file)",
    )
    t.add_argument(
        "--objective",
        choices=("root", "hub"),
        default="root",
        help="minimise the root forces (default) or the hub loads of rotor.blades blades",
    )
    add_json(t)
    t.set_defaults(func=cmd_tune)
    ip = sub.add_parser(
        "identify", help="the harmonic load from measured root loads (virtual sensing)"
    )
    add_config(ip)
    ip.add_argument("--measured", required=True, metavar="FILE.json")
    ip.add_argument("--unknowns", default="q,l_y,l_z", help="load components to identify")
    ip.add_argument("--station", type=non_negative_float("--station"), help="load station [m]")
    add_json(ip)
    ip.set_defaults(func=cmd_identify)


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
    from ..core.response import ROOT_LOADS
    from ..core.tuning import tune_absorber

    cfg = resolve_config(args.config, args.node)
    try:
        res = tune_absorber(
            cfg,
            args.absorber,
            station=_bounds(args.station, "--station"),
            length=_bounds(args.length, "--length"),
            mass=_bounds(args.mass, "--mass"),
            objective=args.objective,
        )
    except ConfigError as exc:  # the core names its arguments; the user typed options
        if exc.field in TUNE_OPTIONS:
            raise ConfigError(TUNE_OPTIONS[exc.field], exc.value, exc.rule) from None
        raise
    a, a0 = res.absorber, res.initial_absorber
    if args.write_config:
        write_tuned_config(cfg, args.config, res, args.write_config, args.node, args.force)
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
                "bare": {k: pair(v) for k, v in zip(ROOT_LOADS, res.bare)},
                "initial": {k: pair(v) for k, v in zip(ROOT_LOADS, res.initial)},
                "tuned": {k: pair(v) for k, v in zip(ROOT_LOADS, res.tuned)},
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
                        f"{n}/rev": dict(zip(comps, (pair(v) for v in vec[6 * i:6 * i + 6])))
                        for i, n in enumerate(res.hub["orders"])
                    }
                    for which, vec in ((w, res.hub[w]) for w in ("bare", "initial", "tuned"))
                },
            }
        if args.write_config:
            out["written"] = args.write_config
        write_json(out)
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


def write_tuned_config(cfg, source, res, out_path, args_node=None, force=False):
    """Copy the config's parameters with the tuned absorber into a new params file.

    Never over an existing file unless ``force``, and then only over a config ``tune``
    wrote itself, unchanged (``io.safe``): a user's config, the input's included, stays.
    """
    from ..io.safe import UnsafeOutput, publish_text
    import yaml
    from ..config import load_parameters
    from ..config import paper, flat_parameters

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
    text = (
        f"# tuned by rotor-pendulum tune --absorber {a.name}: J {res.initial_objective:.4f} "
        f"-> {res.objective:.4f}\n"
        + yaml.safe_dump(
            {"/**": {"ros__parameters": nested}}, sort_keys=False, default_flow_style=None
        )
    )
    try:
        publish_text(out_path, text, "tune", force)
    except UnsafeOutput as exc:
        raise ConfigError("--write-config", out_path, str(exc).split(": ", 1)[-1]) from None
    except OSError as exc:
        raise ConfigError(
            "--write-config", out_path, f"cannot be written ({exc.strerror})"
        ) from None


def _measured_file(path):
    """The measurements of ``identify --measured FILE`` (one line naming the field on a
    broken rule)."""
    from ..core.estimator import check_rotor_speed
    from ..core.errors import InputError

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
    from ..core import BladeSystem
    from ..core.identify import identify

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
        from ..core.hub import hub_harmonics

        harm = hub_harmonics(
            {harmonic: res.predicted["root_loads"]}, cfg.blades, cfg.blade.hub_offset, W
        )
        out["predicted"]["hub"] = {
            "blades": cfg.blades,
            "harmonics": [h.as_dict() for h in harm],
        }
    if args.json:
        write_json(out)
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
