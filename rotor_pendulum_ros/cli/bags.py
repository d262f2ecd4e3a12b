"""``replay``, ``campaign`` and ``reindex``: bags through the estimator, one or many, and
a cut or damaged recording made readable."""

from __future__ import annotations

import os
import sys

from ..core.errors import ConfigError
from .common import (
    add_config,
    add_harmonic_orders,
    add_json,
    positive_float,
    positive_int,
    resolve_config,
    tolerance_arg,
    write_json,
)


def register(sub):
    """Add ``campaign``, ``replay`` and ``reindex`` to the sub-command parsers ``sub``."""
    cp = sub.add_parser(
        "campaign", help="replay many bags on Dask distributed: one table and one report"
    )
    cp.add_argument(
        "inputs", nargs="+", metavar="BAG", help="bag folders, .mcap files, folders of bags"
    )
    add_config(cp, positional=False)
    cp.add_argument("--out", required=True, metavar="DIR")
    cp.add_argument(
        "--workers",
        type=positive_int("--workers"),
        help="start a LocalCluster of N worker processes (default: the machine's cores)",
    )
    cp.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler")
    add_harmonic_orders(cp)
    cp.add_argument(
        "--force", action="store_true", help="redo bags done before (their outputs replaced)"
    )
    cp.add_argument("--no-report", action="store_true", help="no plots and no campaign.md")
    add_time_limit(cp, "each bag's replay stops after S seconds: its row says so")
    add_json(cp)
    cp.set_defaults(func=cmd_campaign)
    rp = sub.add_parser(
        "replay", help="run a bag through the estimator: outputs bag, CSV, plots, summary"
    )
    rp.add_argument("input", metavar="IN", help="rosbag2 folder (metadata.yaml) or a bare .mcap")
    add_config(rp, positional=False)
    rp.add_argument("--out", required=True, metavar="OUTDIR")
    rp.add_argument(
        "--topics",
        nargs="*",
        metavar="ROLE=TOPIC",
        help="input topics, e.g. rotor_speed=/heli/rotor harmonic_load=/heli/load",
    )
    rp.add_argument("--joint", default="main_rotor", help="JointState joint carrying Omega")
    add_harmonic_orders(rp)
    rp.add_argument("--no-plots", action="store_true")
    rp.add_argument(
        "--modes-tolerance",
        type=tolerance_arg("--modes-tolerance"),
        metavar="RAD_S",
        help="recompute natural frequencies after Omega moved this much (default: as the "
        "node, 0.5); 'once': at the first speed only",
    )
    rp.add_argument(
        "--force",
        action="store_true",
        help="replace replay's own earlier outputs in OUTDIR (never anything else)",
    )
    add_time_limit(rp, "stop after S seconds (exit 2, the outputs marked partial)")
    add_json(rp)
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
    add_json(ri)
    ri.set_defaults(func=cmd_reindex)


def _topic_map(items):
    """{input role: topic} of ``--topics ROLE=TOPIC ...`` (roles: ``contract.parse_role``)."""
    from ..contract import ROLE_RULE, parse_role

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
        from ..config import load_parameters

        return tuple(load_parameters(config_path, node).get("harmonic_orders") or ())
    return ()


def _replay_estimator(args):
    """The estimator replay and campaign run: the config's, with the node's default
    settings and the further orders of ``--harmonic-orders`` (or the file's)."""
    from ..core.estimator import (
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


def add_time_limit(parser, help):
    """``--time-limit S``: a finite number of seconds > 0."""
    parser.add_argument(
        "--time-limit", type=positive_float("--time-limit"), metavar="S", help=help
    )


def cmd_replay(args):
    from ..replay import print_summary, replay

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
        time_limit=args.time_limit,
    )
    if args.json:
        write_json(summary.as_dict())
    else:
        print_summary(summary)
    return 0


def cmd_campaign(args):
    """Replay many bags on Dask distributed (``campaign``)."""
    from ..campaign import run_campaign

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
        time_limit=args.time_limit,
    )
    if args.json:
        write_json(res)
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


def cmd_reindex(args):
    from ..io.bag import reindex

    rep = reindex(args.bag, force=args.force)
    if args.json:
        write_json(rep)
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
