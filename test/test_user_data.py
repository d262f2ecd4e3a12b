"""Every byte of a user's is intact after every run of a tool that writes, with and without
--force: output trees made by hypothesis with the user's files, folders and symbolic links
(to files and folders outside) in every place replay, a campaign task, the campaign's own
files, reindex, tune and report write.  A run may refuse (one line, a RotorPendulumError);
it may never change, delete or write through anything it did not write itself."""

import os
import shutil
from types import SimpleNamespace

from hypothesis import HealthCheck, given, settings, strategies as st
import pytest

from rotor_pendulum_ros.core.errors import RotorPendulumError
from rotor_pendulum_ros.io.safe import MANIFEST

from helpers import paper_config, short_bag

KINDS = ("absent", "file", "link_to_file", "link_to_folder", "folder", "dangling_link")
REPLAY_NAMES = (
    "replay.csv", "summary.json", "root_loads.png", "campbell.png", "hub_loads.png",
    "sensing.csv", "bag", "bag/metadata.yaml", "bag/replay_0.mcap", MANIFEST,
)


def _place(root, outside, rel, kind, data):
    """Put a user's object of ``kind`` at ``root/rel``; returns what to check later."""
    path = os.path.join(root, rel)
    if kind == "absent" or os.path.lexists(path):
        return None
    parent = os.path.dirname(path)
    if not os.path.isdir(parent) or os.path.islink(parent):
        return None  # inside a user's object already placed: that one is checked
    target = os.path.join(outside, rel.replace("/", "_"))
    if kind == "file":
        with open(path, "wb") as fh:
            fh.write(data)
    elif kind == "folder":
        os.mkdir(path)
        with open(os.path.join(path, "mine.txt"), "wb") as fh:
            fh.write(data)
    elif kind == "link_to_file":
        with open(target, "wb") as fh:
            fh.write(data)
        os.symlink(target, path)
    elif kind == "link_to_folder":
        os.mkdir(target)
        with open(os.path.join(target, "mine.txt"), "wb") as fh:
            fh.write(data)
        os.symlink(target, path)
    else:  # a link to nothing
        os.symlink(target + ".nowhere", path)
    return path


def _snapshot(paths, outside):
    """What must stay: every placed object (link targets, folder contents, bytes) and
    everything outside."""
    snap = {}
    for p in paths:
        if os.path.islink(p):
            snap[p] = ("link", os.readlink(p))
        elif os.path.isdir(p):
            snap[p] = ("dir", _contents(p))
        else:
            snap[p] = ("file", open(p, "rb").read())
    for dp, _, fs in os.walk(outside):
        for f in fs:
            full = os.path.join(dp, f)
            snap[full] = ("file", open(full, "rb").read())
    return snap


def _contents(folder):
    """{relative path: bytes, ('link', target) or None for a folder} of a user's folder."""
    out = {}
    for dp, dirs, files in os.walk(folder):
        for d in dirs:
            full = os.path.join(dp, d)
            out[os.path.relpath(full, folder)] = ("link", os.readlink(full)) if os.path.islink(
                full) else None
        for f in files:
            full = os.path.join(dp, f)
            out[os.path.relpath(full, folder)] = (
                ("link", os.readlink(full)) if os.path.islink(full) else open(full, "rb").read()
            )
    return out


def _check(snap):
    for p, (kind, value) in snap.items():
        assert os.path.lexists(p), f"{p} was removed"
        if kind == "link":
            assert os.path.islink(p) and os.readlink(p) == value, f"{p} was changed"
        elif kind == "dir":
            assert not os.path.islink(p) and os.path.isdir(p), f"{p} was changed"
            now = _contents(p)
            assert {k: v for k, v in now.items() if k in value} == value, f"{p} was changed"
        else:
            assert not os.path.islink(p) and open(p, "rb").read() == value, f"{p} was changed"


def _tree(names):
    return st.fixed_dictionaries(
        {n: st.sampled_from(KINDS) for n in names}
    ).flatmap(lambda kinds: st.tuples(st.just(kinds), st.binary(min_size=0, max_size=64),
                                      st.booleans(), st.booleans()))


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return short_bag(tmp_path_factory.mktemp("in") / "short", n=12)


@pytest.fixture(scope="module")
def estimator():
    from rotor_pendulum_ros.core.estimator import Estimator

    return Estimator(paper_config("paper_table2_spherical"))


def _fresh(tmp_path_factory):
    base = tmp_path_factory.mktemp("case")
    out, outside = base / "out", base / "outside"
    out.mkdir()
    outside.mkdir()
    return str(out), str(outside)


def _arrange(out, outside, kinds, data, earlier, run_tool):
    """An earlier run of the tool first (``earlier``: its own outputs are there too), then
    the user's objects where the tool has no file."""
    if earlier:
        try:
            run_tool(False)
        except RotorPendulumError:
            pass
    placed = [p for rel, k in kinds.items() if (p := _place(out, outside, rel, k, data))]
    return _snapshot(placed, outside)


SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


@pytest.mark.slow
@SETTINGS
@given(case=_tree(REPLAY_NAMES))
def test_replay_never_harms_a_users_file(case, bag, estimator, tmp_path_factory):
    from rotor_pendulum_ros.replay import replay

    kinds, data, earlier, force = case
    out, outside = _fresh(tmp_path_factory)

    def run(force):
        replay(bag, estimator, out, plots=False, parallel=False, force=force)

    snap = _arrange(out, outside, kinds, data, earlier, run)
    try:
        run(force)
    except RotorPendulumError:
        pass
    _check(snap)


@pytest.mark.slow
@settings(SETTINGS, max_examples=10)  # a task converts to Parquet too: 0.8 s an example
@given(case=_tree(("short", "short/replay.csv", "short/outputs.parquet",
                   "short/campaign_row.json", "short/" + MANIFEST)))
def test_a_campaign_task_never_harms_a_users_file(case, bag, estimator, tmp_path_factory):
    pytest.importorskip("pyarrow")
    from rotor_pendulum_ros.campaign import replay_task

    kinds, data, earlier, force = case
    out, outside = _fresh(tmp_path_factory)

    def run(force):
        row = replay_task("short", str(bag), estimator.config, estimator.settings, out,
                          force=force, plots=False)
        if row["error"]:
            raise RotorPendulumError(row["error"])

    snap = _arrange(out, outside, kinds, data, earlier, run)
    try:
        run(force)
    except RotorPendulumError:
        pass
    _check(snap)


@pytest.mark.slow
@SETTINGS
@given(case=_tree(("campaign.json", "outputs.parquet", "campaign.md", "campbell.png",
                   MANIFEST)))
def test_the_campaigns_own_files_never_harm_a_users(case, tmp_path_factory):
    from rotor_pendulum_ros.campaign import _publish

    kinds, data, earlier, _ = case
    out, outside = _fresh(tmp_path_factory)

    def run(_force):
        stage = os.path.join(out, ".stage")
        os.makedirs(stage, exist_ok=True)
        staged = {}
        for name in ("campaign.json", "outputs.parquet", "campaign.md", "campbell.png"):
            staged[name] = os.path.join(stage, name)
            with open(staged[name], "w") as fh:
                fh.write("campaign's")
        try:
            _publish(out, staged)
        finally:
            shutil.rmtree(stage)

    snap = _arrange(out, outside, kinds, data, earlier, run)
    try:
        run(True)
    except RotorPendulumError:
        pass
    _check(snap)


@pytest.mark.slow
@SETTINGS
@given(case=_tree(("short_0.recovered.mcap", "metadata.yaml", "metadata.yaml.orig",
                   MANIFEST)))
def test_reindex_never_harms_a_users_file(case, tmp_path_factory):
    from rotor_pendulum_ros.io.bag import reindex

    kinds, data, earlier, force = case
    out, outside = _fresh(tmp_path_factory)
    short_bag(os.path.join(out, "b"), n=8)
    os.remove(os.path.join(out, "b", "metadata.yaml"))
    with open(os.path.join(out, "b", "short_0.mcap"), "r+b") as fh:  # cut: needs recovery
        fh.truncate(os.path.getsize(fh.name) - 40)
    folder = os.path.join(out, "b")

    def run(force):
        reindex(folder, force=force)

    snap = _arrange(folder, outside, kinds, data, earlier, run)
    try:
        run(force)
    except RotorPendulumError:
        pass
    _check(snap)


@pytest.mark.slow
@SETTINGS
@given(case=_tree(("tuned.yaml", MANIFEST)))
def test_tune_never_harms_a_users_config(case, tmp_path_factory):
    """``tune --write-config tuned.yaml``: a user's file there (the input config itself, say)
    is never replaced, with or without --force."""
    from rotor_pendulum_ros.cli.design import write_tuned_config
    from rotor_pendulum_ros.config import paper

    kinds, data, earlier, force = case
    out, outside = _fresh(tmp_path_factory)
    cfg = paper_config("paper_table2_spherical")
    res = SimpleNamespace(absorber=cfg.absorbers[0], initial_objective=0.7, objective=0.4)
    path = os.path.join(out, "tuned.yaml")

    def run(force):
        write_tuned_config(cfg, paper.DEFAULT_CASE, res, path, force=force)

    snap = _arrange(out, outside, kinds, data, earlier, run)
    try:
        run(force)
    except RotorPendulumError:
        pass
    _check(snap)


@pytest.mark.slow
@SETTINGS
@given(case=_tree(("report.md", "campbell.png", "determinant.png", "frequency_response.png",
                   MANIFEST)))
def test_report_never_harms_a_users_file(case, tmp_path_factory, monkeypatch):
    from rotor_pendulum_ros import report as R

    kinds, data, earlier, force = case
    out, outside = _fresh(tmp_path_factory)

    def fake(config, stage, source):  # the figures' bytes do not matter here: the writes do
        files = {}
        for k, name in (("campbell", "campbell.png"), ("determinant", "determinant.png"),
                        ("frequency_response", "frequency_response.png"),
                        ("report", "report.md")):
            with R.create(os.path.join(stage, name)) as fh:
                fh.write("report's")
            files[k] = os.path.join(stage, name)
        return files

    monkeypatch.setattr(R, "_write", fake)

    def run(force):
        R.write_report(None, out, force=force)

    snap = _arrange(out, outside, kinds, data, earlier, run)
    try:
        run(force)
    except RotorPendulumError:
        pass
    _check(snap)
