"""``demo`` and ``report``: the main job (the node on the default, the sample bag played
into it, recorded, replayed, compared) and the paper reproduction report."""

from __future__ import annotations

import os
import sys

from .common import add_config, add_json, positive_float, resolve_config, write_json


def register(sub):
    """Add ``demo`` and ``report`` to the sub-command parsers ``sub``."""
    d = sub.add_parser(
        "demo",
        help="the node on the default config, the sample bag played into it, recorded, replayed",
    )
    d.add_argument("--bag", help="input bag (default: the installed bags/sample_runup)")
    d.add_argument("--config", help="params file for the node (default: embedded)")
    d.add_argument("--rate", type=positive_float("--rate"), default=4.0, help="playback speed-up")
    d.add_argument("--out", default="out/demo", metavar="DIR")
    d.add_argument(
        "--force", action="store_true", help="replace the demo's own earlier outputs in DIR"
    )
    d.set_defaults(func=cmd_demo)
    rep = sub.add_parser("report", help="paper reproduction tables (Markdown) and figures")
    add_config(rep)
    rep.add_argument("--out", required=True, metavar="DIR")
    rep.add_argument(
        "--force", action="store_true", help="replace the report's own earlier files in DIR"
    )
    add_json(rep)
    rep.set_defaults(func=cmd_report)


def compare_live_and_replay(live_bag, replay_bag, rtol=1e-6):
    """Live node outputs against the replay's, matched by stamp (the newest input's).

    Returns (matched, total, agreeing): a live output agrees when it equals the replay
    output of the same stamp to ``rtol``.  Where the two input topics interleave
    differently over DDS than in the bag (a load overtaking a rotor speed), the node has
    computed on another pair of inputs than the replay for that stamp; those do not agree.
    """
    from ..io.bag import BagReader
    from ..io.cdr import decode_wrench_stamped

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


def cmd_demo(args):
    from ..core.estimator import Estimator
    from ..replay import print_summary, replay
    from ..ros.demo import run_demo
    from ..share import share_path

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


def cmd_report(args):
    from ..report import write_report

    cfg = resolve_config(args.config, args.node)
    files = write_report(
        cfg, args.out, source=os.path.basename(str(cfg.source)), force=args.force
    )
    if args.json:
        write_json(files)
    else:
        for k, v in files.items():
            sys.stdout.write(f"{k}: {v}\n")
    return 0
