"""``import``: a BModes blade deck (``config.bmodes``) or an OpenFAST ElastoDyn blade
(``config.elastodyn``) as this package's params file."""

from __future__ import annotations

import sys

from ..core.errors import ConfigError
from .common import float_arg


def register(sub):
    """Add ``import`` to the sub-command parsers ``sub``."""
    p = sub.add_parser(
        "import",
        help="write a BModes blade deck (.bmi and its section file) or an ElastoDyn blade "
        "(the main .dat and its BldFile) as a params file",
    )
    p.add_argument("deck", metavar="DECK.bmi|ELASTODYN.dat")
    p.add_argument("--out", required=True, metavar="CONFIG.yaml")
    p.add_argument(
        "--max-frequency", type=float_arg("--max-frequency", strict=True), metavar="RAD_S",
        help="the natural frequencies' band (default: the config default, 450 rad/s)",
    )
    p.add_argument(
        "--without-precone", action="store_true",
        help="take a coned blade in the plane of rotation, as pyBModes does (said in the "
        "file)",
    )
    p.add_argument(
        "--gj-ratio", type=float_arg("--gj-ratio", strict=True), default=None, metavar="R",
        help="ElastoDyn only (it has no torsion stiffness): GJ = R x max(FlpStff, EdgStff) "
        "(default 100: rigid, as ElastoDyn assumes)",
    )
    p.add_argument(
        "--gyration-radius", type=float_arg("--gyration-radius", strict=True), default=None,
        metavar="M", help="ElastoDyn only (it has no rotary inertias): flp_iner = edge_iner "
        "= BMassDen r^2 (default 0.01 m)",
    )
    p.add_argument(
        "--force", action="store_true",
        help="replace a CONFIG.yaml that import wrote itself (never another file)",
    )
    p.set_defaults(func=cmd_import)


def cmd_import(args):
    """Write the params file of ``args.deck``; one line on stdout naming it."""
    from ..io.safe import UnsafeOutput, publish_text

    if args.deck.lower().endswith(".bmi"):
        from ..config.bmodes import deck_yaml

        for opt in ("gj_ratio", "gyration_radius"):
            if getattr(args, opt) is not None:
                raise ConfigError(f"--{opt.replace('_', '-')}", getattr(args, opt),
                                  "is for ElastoDyn blades (a BModes deck has the property)")
        text = deck_yaml(args.deck, args.max_frequency, args.without_precone)
    else:
        from ..config import elastodyn as E

        text = E.elastodyn_yaml(
            args.deck, args.max_frequency, args.without_precone,
            E.GJ_RATIO if args.gj_ratio is None else args.gj_ratio,
            E.GYRATION_RADIUS if args.gyration_radius is None else args.gyration_radius,
        )
    try:
        publish_text(args.out, text, "import", args.force)
    except UnsafeOutput as exc:
        raise ConfigError("--out", args.out, str(exc).split(": ", 1)[-1]) from None
    except OSError as exc:
        raise ConfigError("--out", args.out, f"cannot be written ({exc.strerror})") from None
    sys.stdout.write(f"params file written to {args.out} (from {args.deck})\n")
    return 0
