"""The configuration reference as Markdown tables, generated from the schema:
``python -m rotor_pendulum_ros.config.markdown`` prints them (``docs/configuration.md``)."""

from __future__ import annotations

from ..core.rules import REQUIRED
from .schema import NODE_SCHEMA, SCHEMA, is_live


def schema_markdown():
    """The table of configuration keys (docs/configuration.md)."""
    lines = ["| key | type | unit | rule | default | meaning |", "|---|---|---|---|---|---|"]
    for k in SCHEMA:
        d = (
            "required"
            if k.default is REQUIRED
            else ("-" if k.default is None else repr(k.default))
        )
        lines.append(f"| `{k.name}` | {k.kind} | {k.unit} | {k.rule} | {d} | {k.doc} |")
    return "\n".join(lines)


def node_markdown():
    """The table of the node's own parameters (docs/configuration.md)."""
    lines = [
        "| parameter | type | unit | rule | default | live | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in NODE_SCHEMA:
        d = "NaN" if isinstance(k.default, float) and k.default != k.default else repr(k.default)
        lines.append(
            f"| `{k.name}` | {k.kind} | {k.unit} | {k.rule} | {d} | "
            f"{'yes' if is_live(k.name) else 'no'} "
            f"| {k.doc} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown())
    print()
    print(node_markdown())
