"""Package skeleton: colcon sees an ament_python package; the core is ROS-free."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from helpers import ROOT


@pytest.mark.network
def test_package_xml_format3_with_exec_depends():
    root = ET.parse(os.path.join(ROOT, "package.xml")).getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "rotor_pendulum_ros"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "geometry_msgs", "diagnostic_msgs"} <= deps
    assert root.find("export/build_type").text == "ament_python"


#: module -> rosdep key, for the modules the package imports from outside the standard
#: library (ROS packages are their own keys)
ROSDEP_KEY = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "rosbags": "python3-rosbags-pip",
    "mcap": "python3-mcap-pip",
    # the mcap package's own requirements (Requires-Dist: lz4, zstandard), installed with it;
    # the bag reader bounds their decompression itself
    "zstandard": "python3-mcap-pip",
    "lz4": "python3-mcap-pip",
}
#: the campaign's optional extra (setup.py extras_require, requirements/campaign.txt): not
#: a dependency of the ROS package, and each import says how to install it when missing
OPTIONAL = {"dask", "distributed", "pyarrow", "threadpoolctl"}
#: the python3-* keys of package.xml that ros/rosdistro's rosdep/python.yaml defines
#: (looked up in rosdistro 8468e88 of 2026-08-22); any other must be in requirements/rosdep.yaml
ROSDISTRO_KEYS = {
    "python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib",
    "python3-rosbags-pip", "python3-pytest", "python3-hypothesis",
}


def _imported_modules():
    import ast

    out = set()
    pkg = os.path.join(ROOT, "rotor_pendulum_ros")
    for dirpath, _, files in os.walk(pkg):
        for f in files:
            if f.endswith(".py"):
                tree = ast.parse(open(os.path.join(dirpath, f)).read())
                for node in ast.walk(tree):
                    if isinstance(node, ast.Import):
                        out.update(a.name.split(".")[0] for a in node.names)
                    elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                        out.add(node.module.split(".")[0])
    return out - set(sys.stdlib_module_names) - {"rotor_pendulum_ros"}


def test_every_import_is_a_dependency_with_a_rosdep_key():
    """Each module the package imports is an exec_depend of package.xml (mcap was not), and
    each python3-* key resolves: rosdistro defines it, or requirements/rosdep.yaml does, in
    rosdep's source layout (a pip installer per platform)."""
    import yaml

    root = ET.parse(os.path.join(ROOT, "package.xml")).getroot()
    deps = {e.text for e in root.findall("exec_depend")}
    tests = {e.text for e in root.findall("test_depend")}
    missing = sorted(
        m for m in _imported_modules() - OPTIONAL if ROSDEP_KEY.get(m, m) not in deps
    )
    assert missing == [], f"imported but not in package.xml: {missing}"
    own = yaml.safe_load(open(os.path.join(ROOT, "requirements", "rosdep.yaml")))
    for key in sorted(k for k in deps | tests if k.startswith("python3-")):
        if key in ROSDISTRO_KEYS:
            continue
        assert key in own, f"{key}: neither rosdistro's nor requirements/rosdep.yaml's"
        for platform in ("debian", "ubuntu"):
            assert own[key][platform]["pip"]["packages"], (key, platform)


@pytest.mark.process
def test_colcon_lists_ros_ament_python(tmp_path):
    """colcon sees an ament_python package (its log goes to a temporary folder, not into
    the checkout)."""
    colcon = shutil.which("colcon", path=os.path.dirname(sys.executable)) or shutil.which("colcon")
    if colcon is None:
        pytest.skip("colcon not installed")
    p = subprocess.run(
        [colcon, "--log-base", str(tmp_path / "log"), "list", "--base-paths", ROOT],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=str(tmp_path),
    )
    assert p.returncode == 0, p.stderr
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("rotor_pendulum_ros")]
    assert line and "(ros.ament_python)" in line[0], p.stdout


@pytest.mark.network
@pytest.mark.process
def test_core_imports_no_ros():
    code = (
        "import sys, rotor_pendulum_ros.core, rotor_pendulum_ros.cli; "
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rosidl_runtime_py', 'sensor_msgs', 'geometry_msgs')]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr


def _doc(*parts):
    return open(os.path.join(ROOT, *parts), encoding="utf-8").read()


def test_configuration_reference_is_the_schema():
    """docs/configuration.md's tables are the schema's (regenerate them with
    ``python -m rotor_pendulum_ros.config.markdown``)."""
    from rotor_pendulum_ros.config.markdown import node_markdown, schema_markdown

    text = _doc("docs", "configuration.md")
    assert schema_markdown() in text and node_markdown() in text


def test_every_test_the_docs_name_exists():
    """The README and docs/ cite tests as ``file.py::test_name``: each one exists."""
    import re

    docs = sorted(f for f in os.listdir(os.path.join(ROOT, "docs")) if f.endswith(".md"))
    texts = [_doc("README.md")] + [_doc("docs", f) for f in docs]
    cited = [c for t in texts for c in re.findall(r"(test_\w+\.py)::(test_\w+)", t)]
    assert len(cited) > 20
    for f, name in cited:
        src = open(os.path.join(ROOT, "test", f), encoding="utf-8").read()
        assert f"def {name}(" in src, f"{f}::{name}"


def test_readme_is_a_landing_page():
    """At most 200 lines; every document it points to exists; no history in README or
    docs (dates, sessions, commit hashes: that is CHANGELOG.md's)."""
    import re

    readme = _doc("README.md")
    assert len(readme.splitlines()) <= 200
    for link in re.findall(r"\]\(((?:docs/|CHANGELOG|VALIDATION)[^)#]*)", readme):
        assert os.path.exists(os.path.join(ROOT, link)), link
    for name in ["README.md"] + [f"docs/{f}" for f in os.listdir(os.path.join(ROOT, "docs"))
                                 if f.endswith(".md")]:
        text = _doc(*name.split("/"))
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), f"{name}: a date"
        history = r"\b(previous|earlier|this) (session|stop)s?\b|\bused to (be|take|give|have)\b"
        assert not re.search(history, text, re.I), name
        assert not re.search(r"git (worktree add|checkout) \S+ [0-9a-f]{7,40}\b", text), name


def test_validation_matrix_rows_name_existing_tests():
    """VALIDATION.md is written by tools/validation.py from test results: every row names a
    test that exists, and the paper's tables are in it."""
    import re

    text = open(os.path.join(ROOT, "VALIDATION.md"), encoding="utf-8").read()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "`test/" in ln]
    assert len(rows) > 40
    for ln in rows:
        f, name = re.search(r"`test/(test_\w+\.py)::(test_\w+)", ln).groups()
        src = open(os.path.join(ROOT, "test", f), encoding="utf-8").read()
        assert f"def {name}(" in src, ln
    assert any("Table 1" in r for r in rows) and any("Table 2" in r for r in rows)
