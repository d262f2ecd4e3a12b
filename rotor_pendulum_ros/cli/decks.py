"""``import``: a BModes blade deck as this package's params file (``config.bmodes``)."""

from __future__ import annotations

import sys

from ..core.errors import ConfigError
from .common import float_arg


def register(sub):
    """Add ``import`` to the sub-command parsers ``sub``."""
    p = sub.add_parser(
        "import",
        help="write a BModes blade deck (.bmi and its section file) as a params file",
    )
    p.add_argument("deck", metavar="DECK.bmi")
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
        "--force", action="store_true",
        help="replace a CONFIG.yaml that import wrote itself (never another file)",
    )
    p.set_defaults(func=cmd_import)


def cmd_import(args):
    """Write the params file of ``args.deck``; one line on stdout naming it."""
    from ..config.bmodes import deck_yaml
    from ..io.safe import UnsafeOutput, publish_text

    text = deck_yaml(args.deck, args.max_frequency, args.without_precone)
    try:
        publish_text(args.out, text, "import", args.force)
    except UnsafeOutput as exc:
        raise ConfigError("--out", args.out, str(exc).split(": ", 1)[-1]) from None
    except OSError as exc:
        raise ConfigError("--out", args.out, f"cannot be written ({exc.strerror})") from None
    sys.stdout.write(f"params file written to {args.out} (from {args.deck})\n")
    return 0
