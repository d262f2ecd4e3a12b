"""The structure in docs/architecture.md is the code's: every module listed with the parts
of the package it may import, checked against each module's imports (every level, read
from the source, not by importing); no ROS outside the adapter; no import cycle at module
level; no private name imported across modules."""

import ast
import os
import re

import pytest

from helpers import ROOT

PKG = "rotor_pendulum_ros"
#: top-level names of ROS packages (what a ROS-free module must never import)
ROS = {
    "rclpy",
    "rcl_interfaces",
    "builtin_interfaces",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "lifecycle_msgs",
    "rosgraph_msgs",
    "rosidl_runtime_py",
}
#: ROS-free modules that may import ROS packages, and which
ROS_ALLOWED = {
    "share": {"ament_index_python"},  # optional: finds an install's share folder
}


def _modules():
    """{module: (path, is_package)} of the package's sources."""
    out = {}
    for dp, _, files in os.walk(os.path.join(ROOT, PKG)):
        for f in files:
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(dp, f), ROOT)[:-3].replace(os.sep, ".")
                is_pkg = rel.endswith(".__init__")
                out[rel[: -len(".__init__")] if is_pkg else rel] = (os.path.join(dp, f), is_pkg)
    return out


def _imports(mod, path, is_pkg, top_level_only=False):
    """[(target module, imported names, line)] of a module's imports."""
    tree = ast.parse(open(path, encoding="utf-8").read())
    nodes = tree.body if top_level_only else ast.walk(tree)
    out = []
    for n in nodes:
        if isinstance(n, ast.Import):
            out += [(a.name, [], n.lineno) for a in n.names]
        elif isinstance(n, ast.ImportFrom):
            if n.level:
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                base = base[: len(base) - (n.level - 1)]
                target = ".".join(base + ([n.module] if n.module else []))
            else:
                target = n.module
            out.append((target, [a.name for a in n.names], n.lineno))
    return out


def _part(mod):
    """The package part of a module (``core`` of ``rotor_pendulum_ros.core.model``)."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def _table():
    text = open(os.path.join(ROOT, "docs", "architecture.md"), encoding="utf-8").read()
    rows = re.findall(r"^\| `(rotor_pendulum_ros[\w.]*)` \| [^|]+ \| ([^|]+) \|$", text, re.M)
    return {m: set() if a.strip() == "-" else {p.strip() for p in a.split(",")} for m, a in rows}


def _internal_targets(mod, path, is_pkg, modules, top_level_only=False):
    """The package modules a module imports (a name imported from a package counts as its
    submodule when it is one)."""
    out = []
    for target, names, line in _imports(mod, path, is_pkg, top_level_only):
        if not target.startswith(PKG):
            continue
        subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in modules]
        out += [(t, line) for t in subs] or [(target, line)]
    return out


def test_every_module_is_in_the_table():
    modules, table = _modules(), _table()
    assert set(modules) - set(table) == set(), "modules missing from docs/architecture.md"
    assert set(table) - set(modules) == set(), "docs/architecture.md lists modules not in the code"


@pytest.mark.parametrize("mod", sorted(_modules()))
def test_imports_stay_within_the_layers(mod):
    modules, table = _modules(), _table()
    path, is_pkg = modules[mod]
    allowed = table[mod] | {_part(mod)}
    bad = []
    for target, line in _internal_targets(mod, path, is_pkg, modules):
        part = _part(target)
        if part is not None and part not in allowed:
            bad.append(f"line {line}: {target}")
    assert not bad, f"{mod} may import {sorted(table[mod])}; it imports " + ", ".join(bad)


@pytest.mark.parametrize("mod", sorted(_modules()))
def test_no_ros_outside_the_adapter(mod):
    if _part(mod) == "ros" or mod == f"{PKG}.cli.demo":
        return
    path, is_pkg = _modules()[mod]
    may = ROS_ALLOWED.get(_part(mod) or "", set())
    bad = [
        f"line {line}: {target}"
        for target, _, line in _imports(mod, path, is_pkg)
        if target.split(".")[0] in ROS or (
            target.split(".")[0].startswith("ament_") and target.split(".")[0] not in may
        )
    ]
    assert not bad, f"{mod} imports ROS: " + ", ".join(bad)


def test_no_cycle_among_module_level_imports():
    modules = _modules()

    def runs(t):
        """What importing ``t`` executes: its packages' __init__ and itself."""
        parts = t.split(".")
        return {".".join(parts[:i]) for i in range(2, len(parts) + 1)}

    graph = {
        m: {
            r
            for t, _ in _internal_targets(m, p, k, modules, top_level_only=True)
            for r in runs(t)
            # a module's own packages are already executing when it runs
            if r in modules and r != m and not m.startswith(r + ".")
        }
        for m, (p, k) in modules.items()
    }
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(t):] + [t]))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_no_private_name_imported_across_modules():
    modules = _modules()
    bad = []
    for mod, (path, is_pkg) in modules.items():
        for target, names, line in _imports(mod, path, is_pkg):
            if target.startswith(PKG) and target != mod:
                bad += [f"{mod}:{line} {target}.{n}" for n in names if n.startswith("_")]
    assert not bad, bad
