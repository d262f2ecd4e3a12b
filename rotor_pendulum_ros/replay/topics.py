"""The replay's input topics: which topic of the bag plays which input role.

Roles and their default topics are the contract's (``contract.input_roles``).
"""

from __future__ import annotations
from typing import Iterable

from .. import contract
from ..io.msgdefs import JOINT_STATE
from .errors import ReplayError


def role_type(role):
    """The message type of input role ``role`` (``contract.ROLES``)."""
    return contract.role(role).msgtype


def resolve_topics(
    channels: dict, requested: dict | None = None, orders: Iterable[int] = ()
) -> dict:
    """
    {role: topic in the bag} for the input roles.

    Requested names (``--topics``) are taken as given; otherwise the default name, else the one
    topic of the role's type (a further order's load topics, ``orders``: the default name or the
    one topic ending with it, as under a namespace).  Raises ReplayError naming the topics present
    when a role is ambiguous.
    """
    requested = dict(requested or {})
    present = {t.lstrip("/"): (t, mt) for t, (mt, _) in channels.items()}
    out = {}
    # optional roles found by name (also under a namespace): further orders' loads and
    # virtual sensing's measured root loads
    defaults = contract.input_roles(orders)
    by_name = {r: t for r, t in defaults.items() if "/order_" in r or r == "measured_root_loads"}
    for role, name in by_name.items():
        if role in requested:
            want = requested[role].lstrip("/")
            out[role] = present[want][0] if want in present else requested[role]
            continue
        cands = [t for t in present if t == name or t.endswith("/" + name)]
        if len(cands) == 1:
            out[role] = present[cands[0]][0]
        elif len(cands) > 1:
            raise ReplayError(
                f"the bag has {len(cands)} topics for {role} ({', '.join(sorted(cands))}); "
                f"choose with --topics {role}=TOPIC"
            )
    for role in ("rotor_speed", "harmonic_load", "quadrature"):
        if role in requested:
            want = requested[role].lstrip("/")
            out[role] = present[want][0] if want in present else requested[role]
            continue
        name = defaults[role]
        if name in present:
            out[role] = present[name][0]
            continue
        kind = role_type(role)
        cands = [
            t
            for t, (full, mt) in present.items()
            if mt == kind
            and t not in {v.lstrip("/") for v in out.values()}
            and "/order_" not in t
        ]
        if role == "quadrature":
            cands = [t for t in cands if t.endswith("harmonic_load/quadrature")]
        elif role == "harmonic_load":
            cands = [t for t in cands if not t.endswith("/quadrature")]
        if len(cands) == 1:
            out[role] = present[cands[0]][0]
        elif len(cands) > 1:
            listing = ", ".join(f"{present[t][0]} ({present[t][1]})" for t in sorted(present))
            raise ReplayError(
                f"the bag has {len(cands)} {kind} topics for {role} ({', '.join(sorted(cands))}); "
                f"topics present: {listing}; choose with --topics {role}=TOPIC"
            )
    if "rotor_speed" not in out:
        listing = (
            ", ".join(f"{full} ({mt or '?'})" for full, mt in sorted(present.values())) or "none"
        )
        raise ReplayError(
            f"no rotor-speed topic ({JOINT_STATE}) in the bag; topics present: {listing}; "
            "choose with --topics rotor_speed=TOPIC"
        )
    return out
