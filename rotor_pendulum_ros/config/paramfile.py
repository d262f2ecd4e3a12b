"""ROS 2 parameter files, read exactly as the node reads them (no ROS needed).

The node's parameters come from rcl's YAML parser (``rcl_yaml_param_parser``, through
rclpy); the command line reads the same files with this module, which follows the same
rules, so that a file means one thing to both (tested on the same files through both):

* the document is a mapping of node names (``/**``, ``/*`` and ``**`` wildcards; a name
  without a leading slash is absolute; a namespace may be given as nested mappings), each
  with a ``ros__parameters`` mapping whose nested keys join with dots;
* every section whose name matches the node's fully qualified name applies, **in file
  order, a later one overriding an earlier one** (rclpy: ``/**`` after the node's own
  section wins; before it, it is overridden);
* scalars are typed as rcl types them: quoted or ``!!str`` is a string; otherwise
  ``true/True/TRUE/yes/Yes/YES/y/Y/on/On/ON`` (and the false forms) are booleans, then a
  whole-string C ``strtoll`` (base 0: ``0x1f`` hexadecimal, ``010`` octal) is an integer,
  then a whole-string C ``strtod`` (YAML 1.2 numbers such as ``1.0e12`` and
  ``3.769911184307752e1``; ``.inf``, ``.nan``) is a double, anything else a string (so
  ``7:30`` is a string, not 450 as YAML 1.1 would have it); a number out of range is a
  string, as in rcl;
* a sequence holds scalars of one type (``[1, 2.0]`` is refused, as by rcl); an empty
  sequence is a parameter without a value; aliases are refused, as by rcl.

Hostile files are bounded before anything is built: size, nesting depth, number and length
of scalars; a non-UTF-8 byte names its offset.  Every problem is one ConfigError line.
"""

from __future__ import annotations

import math
import re

import yaml

from ..core.errors import ConfigError

PARAMS_KEY = "ros__parameters"
MAX_BYTES = 8 * 1024 * 1024
MAX_DEPTH = 32
MAX_SCALARS = 400_000
MAX_SCALAR_CHARS = 4096

_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_YAML_FLOATS = {".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan}
for _s in ("", "+", "-"):
    for _v in (".inf", ".Inf", ".INF"):
        _YAML_FLOATS[_s + _v] = -math.inf if _s == "-" else math.inf
_WS = " \t\n\v\f\r"
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1
_DEC = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_HEX = re.compile(r"[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?\d+)?")
_SPECIAL = re.compile(r"[+-]?(?:inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?)", re.IGNORECASE)
_TINY = 2.2250738585072014e-308


def _strtoll(text):
    """C strtoll(text, &end, 0) over the whole string: the int, or None (no full
    conversion, or out of range: errno ERANGE)."""
    s = text.lstrip(_WS)
    m = re.match(r"([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)", s)
    if not m or m.end() != len(s):
        return None
    sign, digits = m.groups()
    if digits[:2] in ("0x", "0X"):
        v = int(digits[2:], 16)
    elif digits.startswith("0"):
        v = int(digits, 8) if len(digits) > 1 else 0
    else:
        if len(digits) > 20:
            return None
        v = int(digits)
    v = -v if sign == "-" else v
    return v if _INT_MIN <= v <= _INT_MAX else None


def _strtod(text):
    """C strtod(text, &end) over the whole string (glibc): the double, or None (no full
    conversion, or errno ERANGE: overflow, or an underflow to zero or a subnormal)."""
    s = text.lstrip(_WS)
    for rx in (_HEX, _SPECIAL, _DEC):
        m = rx.match(s)
        if m and m.end() == len(s):
            break
    else:
        return None
    body = s
    if rx is _SPECIAL:
        neg = body.startswith("-")
        v = math.nan if "n" in body.lower().lstrip("+-")[:1] else math.inf
        return -v if neg else v
    try:
        if rx is _HEX:
            v = float.fromhex(body)
        else:
            mant = re.sub(r"[eE].*$", "", body).lstrip("+-").replace(".", "")
            if len(body) > MAX_SCALAR_CHARS:
                return None
            v = float(body)
            if (v == 0.0 and mant.strip("0")) or (0.0 < abs(v) < _TINY):
                return None
    except (OverflowError, ValueError):
        return None
    if math.isinf(v):
        return None
    return v


def rcl_scalar(value, style, tag):
    """The value of one scalar as rcl_yaml_param_parser types it."""
    if tag == "tag:yaml.org,2002:str":
        return value
    if style in ("'", '"'):
        return value
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    i = _strtoll(value)
    if i is not None:
        return i
    if value in _YAML_FLOATS:
        return _YAML_FLOATS[value]
    d = _strtod(value)
    if d is not None:
        return d
    return value


def _node_regex(name):
    """rclpy's matching of a section name against a node's fully qualified name."""
    if not name.startswith("/"):
        name = "/" + name
    out, i = "", 0
    while i < len(name):
        if name.startswith("/**", i):
            out += r"(/\w+)*"
            i += 3
        elif name.startswith("/*", i):
            out += r"(/\w+)"
            i += 2
        else:
            out += re.escape(name[i])
            i += 1
    return re.compile(out)


def _mark(ev):
    m = getattr(ev, "start_mark", None)
    return f" at line {m.line + 1}" if m is not None else ""


def parse(text, source="<string>"):
    """The sections of a parameter file: [(node name, {dotted key: value})] in order of
    first appearance (sections of the same name merged, a later key overriding)."""
    if isinstance(text, (bytes, bytearray)):
        if len(text) > MAX_BYTES:
            raise ConfigError(
                source,
                f"{len(text)} bytes",
                f"is larger than a parameter file may be ({MAX_BYTES})",
            )
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(source, f"byte {exc.start}", "is not UTF-8 text") from None
    elif len(text) > MAX_BYTES:
        raise ConfigError(
            source,
            f"{len(text)} characters",
            f"is larger than a parameter file may be ({MAX_BYTES})",
        )
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    sections = {}
    order = []
    # the parse state: a stack of ("map", key-pending, path) / ("seq", values) frames
    stack = []
    node_path = []  # node-name keys above ros__parameters
    in_params = None  # the parameter dict being filled
    param_path = []
    scalars = 0
    key = None
    seq = None
    try:
        for ev in yaml.parse(text, Loader=loader):
            if isinstance(ev, yaml.AliasEvent):
                raise ConfigError(
                    source,
                    f"alias *{ev.anchor}{_mark(ev)}",
                    "YAML aliases are not supported in ROS 2 parameter files",
                )
            if isinstance(
                ev,
                (
                    yaml.StreamStartEvent,
                    yaml.StreamEndEvent,
                    yaml.DocumentStartEvent,
                    yaml.DocumentEndEvent,
                ),
            ):
                continue
            if isinstance(ev, yaml.ScalarEvent):
                scalars += 1
                if scalars > MAX_SCALARS:
                    raise ConfigError(
                        source,
                        f"more than {MAX_SCALARS} values",
                        "is too large for a parameter file",
                    )
                if len(ev.value) > MAX_SCALAR_CHARS:
                    raise ConfigError(
                        source,
                        f"a value of {len(ev.value)} characters{_mark(ev)}",
                        f"values may have at most {MAX_SCALAR_CHARS}",
                    )
                if seq is not None:
                    seq.append(rcl_scalar(ev.value, ev.style, ev.tag))
                    continue
                if not stack:
                    raise ConfigError(
                        source,
                        ev.value[:40],
                        "must be a ROS 2 parameters file: " "'<node>: {ros__parameters: ...}'",
                    )
                if key is None:
                    if not ev.value:
                        raise ConfigError(
                            source, f"an empty key{_mark(ev)}", "keys must not be empty"
                        )
                    key = ev.value
                    continue
                # a value
                if in_params is None:
                    raise ConfigError(
                        source, f"{key}{_mark(ev)}", f"a value before '{PARAMS_KEY}'"
                    )
                if not ev.value and ev.style not in ("'", '"'):
                    raise ConfigError(".".join(param_path + [key]), "", f"has no value{_mark(ev)}")
                in_params[".".join(param_path + [key])] = rcl_scalar(ev.value, ev.style, ev.tag)
                key = None
            elif isinstance(ev, yaml.SequenceStartEvent):
                if seq is not None:
                    raise ConfigError(
                        ".".join(param_path + [str(key)]),
                        f"a nested sequence{_mark(ev)}",
                        "sequences hold scalars only",
                    )
                if key is None or in_params is None:
                    raise ConfigError(
                        source, f"a sequence{_mark(ev)}", "sequences can only be parameter values"
                    )
                seq = []
            elif isinstance(ev, yaml.SequenceEndEvent):
                name = ".".join(param_path + [key])
                kinds = {type(v) for v in seq}
                if len(kinds) > 1:
                    raise ConfigError(
                        name,
                        seq[:8],
                        "a sequence must hold values of one type "
                        "(write 2.0, not 2, among doubles)",
                    )
                in_params[name] = seq if seq else None
                seq = None
                key = None
            elif isinstance(ev, yaml.MappingStartEvent):
                if seq is not None:
                    raise ConfigError(
                        ".".join(param_path + [str(key)]),
                        f"a mapping in a sequence{_mark(ev)}",
                        "sequences hold scalars only",
                    )
                if len(stack) >= MAX_DEPTH:
                    raise ConfigError(
                        source,
                        f"nesting deeper than {MAX_DEPTH}{_mark(ev)}",
                        "is too deep for a parameter file",
                    )
                if not stack:
                    stack.append(None)
                    continue
                if key is None:
                    raise ConfigError(
                        source, f"a mapping as a key{_mark(ev)}", "keys must be scalars"
                    )
                if in_params is not None:
                    param_path.append(key)
                    stack.append("param")
                elif key == PARAMS_KEY:
                    if not node_path:
                        raise ConfigError(
                            source, f"{PARAMS_KEY}{_mark(ev)}", "needs a node name above it"
                        )
                    name = "/".join(node_path)
                    if name not in sections:
                        sections[name] = {}
                        order.append(name)
                    in_params = sections[name]
                    stack.append("params")
                else:
                    node_path.append(key)
                    stack.append("node")
                key = None
            elif isinstance(ev, yaml.MappingEndEvent):
                if key is not None:
                    raise ConfigError(source, f"{key}{_mark(ev)}", "a key without a value")
                kind = stack.pop() if stack else None
                if kind == "param":
                    param_path.pop()
                elif kind == "params":
                    in_params = None
                elif kind == "node":
                    node_path.pop()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(
            source,
            "<yaml>",
            f"is not valid YAML{where}: {getattr(exc, 'problem', '') or ''}".rstrip(": "),
        ) from None
    if not sections:
        raise ConfigError(
            source, "<no section>", f"needs a '/**:' or '<node name>:' entry with '{PARAMS_KEY}'"
        )
    return [(name, sections[name]) for name in order]


def parameters_for(text, node_fqn, source="<string>"):
    """The flat parameters a node of fully qualified name ``node_fqn`` gets from the file:
    every matching section in file order, later ones overriding.  ConfigError names the
    sections present when none matches."""
    out = {}
    matched = False
    sections = parse(text, source)
    for name, params in sections:
        if _node_regex(name).fullmatch(node_fqn):
            matched = True
            out.update(params)
    if not matched:
        names = ", ".join(n if n.startswith("/") else "/" + n for n, _ in sections[:8])
        raise ConfigError(
            source,
            node_fqn,
            f"has no section for this node (sections: {names}); "
            "use '/**:' or the node's name, or --node NAME",
        )
    return out
