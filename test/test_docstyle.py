"""The public API's docstrings pass ament_pep257 (pydocstyle with ament's convention: the
ROS 2 packages' ``test_pep257.py``), and the package is marked typed (``py.typed``).

The public API is what the public packages export (``__all__`` of ``core``, ``config``,
``contract``, ``session``, ``replay``, ``io.bag``, ``worker``): each function, each class
and each public method or property a class defines."""

import importlib
import inspect
import os

import pytest

from helpers import ROOT

pydocstyle = pytest.importorskip("pydocstyle")

PUBLIC = (
    "rotor_pendulum_ros.core",
    "rotor_pendulum_ros.config",
    "rotor_pendulum_ros.contract",
    "rotor_pendulum_ros.session",
    "rotor_pendulum_ros.replay",
    "rotor_pendulum_ros.io.bag",
    "rotor_pendulum_ros.worker",
)
#: ament_pep257's convention "ament" (ament_pep257/main.py, ``_ament_ignore``)
AMENT_IGNORE = [
    "D100", "D101", "D102", "D103", "D104", "D105", "D106", "D107", "D203", "D212", "D404",
]


def _public_definitions():
    """{(source file, qualified name)} of the public API."""
    out = set()
    for name in PUBLIC:
        mod = importlib.import_module(name)
        for attr in getattr(mod, "__all__", []):
            obj = getattr(mod, attr)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            src = os.path.realpath(inspect.getsourcefile(obj))
            out.add((src, obj.__qualname__))
            if inspect.isclass(obj):
                for m, v in vars(obj).items():
                    if m.startswith("_"):
                        continue
                    if isinstance(v, property) or inspect.isfunction(v) or isinstance(
                        v, (classmethod, staticmethod)
                    ):
                        out.add((src, f"{obj.__qualname__}.{m}"))
    return out


def _qualname(definition):
    names = []
    d = definition
    while d is not None and type(d).__name__ != "Module":
        names.append(d.name)
        d = d.parent
    return ".".join(reversed(names))


def test_public_docstrings_pass_ament_pep257():
    public = _public_definitions()
    files = sorted({f for f, _ in public})
    errors = [
        e
        for e in pydocstyle.check(files, ignore=AMENT_IGNORE)
        if hasattr(e, "definition")
        and (os.path.realpath(e.filename), _qualname(e.definition)) in public
    ]
    shown = [f"{os.path.relpath(e.filename, ROOT)}:{e.line} {e.code} {e.short_desc}"
             for e in errors]
    assert not errors, f"{len(errors)} finding(s):\n" + "\n".join(shown[:40])


def test_package_is_marked_typed():
    """PEP 561: the package ships ``py.typed`` (setup.py's package_data)."""
    assert os.path.isfile(os.path.join(ROOT, "rotor_pendulum_ros", "py.typed"))
    setup = open(os.path.join(ROOT, "setup.py"), encoding="utf-8").read()
    assert "py.typed" in setup


def test_public_api_is_annotated():
    """Every parameter of every public function and method is annotated, and its return
    (``__init__`` aside)."""
    missing = []
    for name in PUBLIC:
        mod = importlib.import_module(name)
        for attr in getattr(mod, "__all__", []):
            obj = getattr(mod, attr)
            fns = [(obj.__qualname__, obj)] if inspect.isfunction(obj) else []
            if inspect.isclass(obj):
                for m, v in vars(obj).items():
                    if m.startswith("_") and m != "__init__":
                        continue
                    v = v.fget if isinstance(v, property) else getattr(v, "__func__", v)
                    if inspect.isfunction(v) and v.__module__ == obj.__module__:
                        fns.append((f"{obj.__qualname__}.{m}", v))
            for q, f in fns:
                sig = inspect.signature(f)
                bare = [
                    p.name
                    for p in sig.parameters.values()
                    if p.name not in ("self", "cls")
                    and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
                    and p.annotation is inspect.Parameter.empty
                ]
                if bare or (sig.return_annotation is inspect.Signature.empty
                            and not q.endswith("__init__")):
                    missing.append(f"{f.__module__}.{q} {bare}")
    assert not missing, missing
