"""A parameter file means one thing to the command line and to the node: our reader
(``config.paramfile``) against rcl's parser as rclpy hands its values to a node, on the same
files; and hostile files are refused in one line, quickly."""

import os

import pytest

from rotor_pendulum_ros.core.errors import ConfigError
from rotor_pendulum_ros.config.paramfile import parameters_for

from helpers import CONFIG_DIR
from helpers import run

SCALARS = """\
/**:
  ros__parameters:
    int_: 85
    double_: 85.0
    yaml12: 3.769911184307752e1
    big: 1.0e12
    clock: 7:30
    octal: 010
    hex: 0x1F
    eight: 08
    quoted: "5"
    single: '2.5'
    tagged: !!str 12
    yes_: yes
    on_: On
    no_: n
    inf_: .inf
    nan_: .nan
    overflow: 1e400
    huge_int: 99999999999999999999
    underscored: 1_000
    neg: -4.5e-3
    plain: hello world
    ints: [1, 2, 3]
    doubles: [1.5, -2.0]
    strings: [a, "b"]
    bools: [true, off]
    nested:
      deeper:
        key: 1.0
"""


def rclpy_overrides(path, name="mynode", namespace=None):
    """What rcl and rclpy make of a params file for a node: {name: value}."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    ctx = Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(path)])
    try:
        node = rclpy.create_node(name, namespace=namespace, context=ctx)
        out = {k: p.value for k, p in node._parameter_overrides.items()}
        node.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)


def _same(a, b):
    assert set(a) == set(b)
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, float) and x != x:
            assert isinstance(y, float) and y != y, k
        else:
            assert type(x) is type(y) and x == y, (k, x, y)


@pytest.mark.network
def test_scalars_typed_as_rcl_types_them(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(SCALARS)
    ours = parameters_for(f.read_text(), "/mynode")
    _same(ours, rclpy_overrides(f))
    # the facts the issue names, explicitly
    assert ours["yaml12"] == 37.69911184307752 and ours["big"] == 1e12 and ours["clock"] == "7:30"
    assert ours["octal"] == 8 and ours["eight"] == 8.0 and ours["overflow"] == "1e400"


@pytest.mark.network
@pytest.mark.parametrize(
    "sections,expect",
    [
        ("/**:\n  ros__parameters:\n    x: 1\nmynode:\n  ros__parameters:\n    x: 2\n", 2),
        ("mynode:\n  ros__parameters:\n    x: 2\n/**:\n  ros__parameters:\n    x: 1\n", 1),
        ("/mynode:\n  ros__parameters:\n    x: 3\nother:\n  ros__parameters:\n    x: 4\n", 3),
    ],
)
def test_section_precedence_as_rclpy(tmp_path, sections, expect):
    """Every matching section applies in file order, a later one overriding: rclpy's rule
    (the node's own section does not always win over /**)."""
    f = tmp_path / "p.yaml"
    f.write_text(sections)
    assert parameters_for(sections, "/mynode")["x"] == expect == rclpy_overrides(f)["x"]


@pytest.mark.network
def test_namespaced_and_wildcard_sections(tmp_path):
    text = (
        "rotor1:\n  est_a:\n    ros__parameters:\n      x: 1\n"
        "/*/est_a:\n  ros__parameters:\n    y: 2\n"
        "/**/est_b:\n  ros__parameters:\n    z: 3\n"
    )
    f = tmp_path / "n.yaml"
    f.write_text(text)
    for name, ns in (("est_a", "/rotor1"), ("est_b", "/rotor1"), ("est_b", "/deep/er")):
        ours = parameters_for(text, f"{ns}/{name}")
        _same(ours, rclpy_overrides(f, name, ns))
    with pytest.raises(ConfigError, match="has no section for this node"):
        parameters_for(text, "/rotor_vibration_estimator")


@pytest.mark.network
@pytest.mark.parametrize(
    "text,rule",
    [
        ("/**:\n  ros__parameters:\n    a: [1, 2.0]\n", "one type"),
        ("/**:\n  ros__parameters:\n    a: &x 1\n    b: *x\n", "aliases"),
        ("/**:\n  ros__parameters:\n    a:\n", "no value"),
    ],
)
def test_files_rcl_refuses_are_refused(tmp_path, text, rule):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=rule):
        parameters_for(text, "/mynode")
    pytest.importorskip("rclpy")
    with pytest.raises(Exception):
        rclpy_overrides(f)


HOSTILE = {
    "billion_laughs": "/**:\n  ros__parameters:\n    a: &a [x, x, x, x, x, x, x, x, x]\n"
    + "".join(
        f"    {chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]\n"
        for i in range(9)
    ),
    "mapping_bomb": "/**:\n  ros__parameters:\n    m0: &m0 {a: 1, b: 1}\n"
    + "".join(
        f"    m{i}: &m{i} {{<<: *m{i - 1}, x{i}: *m{i - 1}, y{i}: *m{i - 1}}}\n"
        for i in range(1, 30)
    ),
    "deep": "/**:\n  ros__parameters:\n"
    + "".join("  " * (i + 2) + f"k{i}:\n" for i in range(2000))
    + "  " * 2002
    + "v: 1\n",
    "digits": "/**:\n  ros__parameters:\n    rotor_speed: " + "9" * 5000 + "\n",
    "digits_4000": open(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml"))
    .read()
    .replace("rotor_speed: ", "rotor_speed: " + "9" * 4000 + "#", 1),
    "flow_deep": "/**:\n  ros__parameters:\n    a: " + "[" * 2000 + "]" * 2000 + "\n",
}


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_yaml_is_one_line(tmp_path, name):
    """Exit 2 with one bounded line (a hang would end in run's time-out)."""
    f = tmp_path / f"{name}.yaml"
    f.write_text(HOSTILE[name])
    p = run("modes", str(f))
    assert p.returncode == 2, p.stderr[-500:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) < 600, lines
    assert str(f) in lines[0] or "rotor_speed" in lines[0], lines


@pytest.mark.process
def test_non_utf8_byte_in_a_comment(tmp_path):
    f = tmp_path / "latin.yaml"
    src = open(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml"), "rb").read()
    f.write_bytes(b"# r\xe9glage\n" + src)
    p = run("modes", str(f))
    assert p.returncode == 2 and "byte 3" in p.stderr and "not UTF-8" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


@pytest.mark.process
@pytest.mark.parametrize("typo", ["max_frequncy", "blade.hub_ofset", "absorbers.pendulum.lenght"])
def test_a_typo_never_flies(tmp_path, typo):
    src = open(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml")).read()
    f = tmp_path / "typo.yaml"
    f.write_text(src.replace("ros__parameters:\n", f"ros__parameters:\n    {typo}: 1.0\n", 1))
    p = run("modes", str(f))
    assert p.returncode == 2 and typo in p.stderr and "not a known key" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
