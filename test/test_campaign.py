"""A campaign of bags on Dask distributed: a LocalCluster and a real scheduler with two
workers started here (loopback only).  Each bag's outputs must equal a plain ``replay`` of
it to the bit (the same function, run here in the test's process); bad inputs are rows
with errors while the rest complete; a worker killed mid-task has its bag redone elsewhere.
"""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("distributed")
pq = pytest.importorskip("pyarrow.parquet")

from helpers import ROOT  # noqa: E402
from helpers import run  # noqa: E402
from helpers import short_bag  # noqa: E402

SAMPLE = os.path.join(ROOT, "bags", "sample_runup")


def _plain(bag, out):
    """The plain ``rotor-pendulum replay`` of a bag (its summary), or None when replay
    refuses it (exit 2): the reference each campaign row must equal."""
    r = run("replay", str(bag), "--out", str(out), "--no-plots", "--json")
    if r.returncode == 2:
        return None, r.stderr
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), None


def _same_outputs(campaign_bag_dir, plain_dir):
    """replay.csv byte for byte, and the output bag's messages record for record."""
    from rotor_pendulum_ros.io.bag import BagReader

    with open(os.path.join(campaign_bag_dir, "replay.csv"), "rb") as a, open(
        os.path.join(plain_dir, "replay.csv"), "rb"
    ) as b:
        assert a.read() == b.read()

    def records(path):
        with BagReader(path) as r:
            return [(m.topic, m.log_time, bytes(m.data)) for m in r.messages()]

    assert records(os.path.join(campaign_bag_dir, "bag")) == records(
        os.path.join(plain_dir, "bag")
    )


@pytest.fixture
def bags(tmp_path):
    d = tmp_path / "bags"
    d.mkdir()
    short_bag(d / "short_a", n=40)
    short_bag(d / "short_b", n=64)
    # a corrupt MCAP: a valid bag's file with its middle zeroed and its end cut off
    short_bag(tmp_path / "src", n=200)
    (mcap,) = [f for f in os.listdir(tmp_path / "src") if f.endswith(".mcap")]
    data = bytearray((tmp_path / "src" / mcap).read_bytes())
    data[len(data) // 3:2 * len(data) // 3] = bytes(len(data) // 3)
    (d / "corrupt.mcap").write_bytes(bytes(data[: len(data) * 5 // 6]))
    (d / "notes.mcap").write_text("not an MCAP file\n")  # not MCAP at all
    return d


@pytest.mark.process
@pytest.mark.slow
def test_local_cluster_equals_plain_replay_reports_bad_inputs_and_skips_done_bags(bags, tmp_path):
    out = tmp_path / "campaign"
    r = run("campaign", str(bags), "--out", str(out), "--workers", "2", "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["engine"]["name"] == "dask" and res["engine"]["workers"] == 2
    rows = {b["name"]: b for b in res["bags"]}
    assert set(rows) == {"short_a", "short_b", "corrupt", "notes"}
    for name in ("short_a", "short_b"):
        plain, _ = _plain(bags / name, tmp_path / f"plain_{name}")
        assert rows[name]["error"] is None and rows[name]["computed"] == plain["computed"]
        assert rows[name]["peak_root_loads"] == plain["peak_root_loads"]
        _same_outputs(out / name, tmp_path / f"plain_{name}")
        # time near a mode by the node's rule: each output's interval to the next, summed
        # where its level is WARN or worse (from the plain replay's CSV, here)
        with open(tmp_path / f"plain_{name}" / "replay.csv", newline="") as fh:
            lv = [(float(r["time_s"]), int(r["level"])) for r in csv.DictReader(fh)]
        dwell = sum(b[0] - a[0] for a, b in zip(lv[:-1], lv[1:]) if a[1] >= 1)
        assert rows[name]["resonance_dwell_s"] == pytest.approx(dwell, abs=1e-9)
    assert "not an MCAP file" in rows["notes"]["error"]
    # the damaged bag: what replay says of it, in its row, nothing lost silently
    plain_c, refused = _plain(bags / "corrupt.mcap", tmp_path / "plain_corrupt")
    if plain_c is None:  # replay refuses it: its row says why
        assert rows["corrupt"]["error"]
    else:  # replay reads past the damage: the row counts the same and names the damage
        assert rows["corrupt"]["computed"] == plain_c["computed"] > 0
        assert rows["corrupt"]["warnings"] == plain_c["warnings"] + [plain_c["error"]]
    # one columnar file: a row per output with its bag's name, as many as were computed
    t = pq.read_table(out / "outputs.parquet", columns=["bag", "m_z_abs_N_m"])
    counts = {b: 0 for b in rows}
    for b in t.column("bag").to_pylist():
        counts[b] += 1
    assert all(counts[b] == rows[b]["computed"] for b in rows)
    for f in ("campaign.md", "peak_root_loads.png", "resonance_dwell.png", "campbell.png"):
        assert (out / f).is_file(), f
    assert not [p for p in os.listdir(out) if p.startswith(".partial")]
    # a rerun skips what is done and redoes only what failed; --force redoes all
    before = os.path.getmtime(out / "short_a" / "replay.csv")
    r2 = run("campaign", str(bags), "--out", str(out), "--workers", "1", "--no-report", "--json")
    rows2 = {b["name"]: b for b in json.loads(r2.stdout)["bags"]}
    assert rows2["short_a"]["skipped"] and rows2["short_b"]["skipped"]
    assert not rows2["notes"]["skipped"] and rows2["notes"]["error"]
    assert os.path.getmtime(out / "short_a" / "replay.csv") == before
    assert pq.read_metadata(out / "outputs.parquet").num_rows == t.num_rows
    r3 = run(
        "campaign", str(bags / "short_a"), "--out", str(out), "--workers", "1", "--force",
        "--no-report", "--json",
    )
    (row3,) = json.loads(r3.stdout)["bags"]
    assert not row3["skipped"] and row3["error"] is None
    _same_outputs(out / "short_a", tmp_path / "plain_short_a")


@pytest.mark.process
@pytest.mark.slow
def test_campaign_never_writes_where_its_input_is_and_keeps_foreign_files(bags, tmp_path):
    r = run("campaign", str(bags), "--out", str(bags / "short_a"), "--workers", "1")
    assert r.returncode == 2 and "never writes where its input is" in r.stderr
    out = tmp_path / "o"
    (out / "short_a").mkdir(parents=True)
    (out / "short_a" / "outputs.parquet").write_text("mine")  # a user's file of our name
    r = run(
        "campaign", str(bags / "short_a"), "--out", str(out), "--workers", "1", "--json", "--force"
    )
    res = json.loads(r.stdout)
    (row,) = res["bags"]
    assert "not a file a campaign wrote" in row["error"]
    assert (out / "short_a" / "outputs.parquet").read_text() == "mine"
    # refused before any work on it: no replay ran, no cluster was started for nothing
    assert row["seconds"] == 0.0 and res["engine"]["workers"] == 0


@pytest.mark.process
def test_without_dask_the_command_says_how_to_install_it(tmp_path):
    code = (
        "import sys; sys.modules['distributed'] = None\n"
        "from rotor_pendulum_ros.cli import main\n"
        f"sys.exit(main(['campaign', {SAMPLE!r}, '--out', {str(tmp_path / 'o')!r}]))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2
    assert "pip install 'rotor_pendulum_ros[campaign]'" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def _dask(*args, **kw):
    exe = os.path.join(os.path.dirname(sys.executable), "dask")
    return subprocess.Popen(
        [exe, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
        cwd=ROOT,
        **kw,
    )


@pytest.mark.process
@pytest.mark.slow
def test_real_scheduler_two_workers_and_a_killed_worker_task_is_redone(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes (no nanny: a killed worker stays
    dead); while the campaign runs, the worker busy on a bag is SIGKILLed: its bag is
    redone on the other worker and every bag ends complete and equal to plain replay."""
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    procs = [
        _dask(
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(sched_file),
        )
    ]
    camp = None
    try:
        t_end = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < t_end:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(
                _dask(
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                )
            )
        client = Client(address, timeout="30s")
        client.wait_for_workers(2, timeout=60)
        pids = client.run(os.getpid)
        inputs = []
        for k in range(3):
            shutil.copytree(SAMPLE, tmp_path / "in" / f"run{k}")
            inputs.append(str(tmp_path / "in" / f"run{k}"))
        out = tmp_path / "campaign"
        camp = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "rotor_pendulum_ros",
                "campaign",
                *inputs,
                "--out",
                str(out),
                "--scheduler",
                address,
                "--json",
                "--no-report",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        killed = None
        t_end = time.monotonic() + 120
        while killed is None and time.monotonic() < t_end and camp.poll() is None:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                time.sleep(1.0)  # well into the bag (a replay here takes several seconds)
                busy = [w for w, keys in client.processing().items() if keys]
                if busy:
                    killed = busy[0]
                    os.kill(pids[killed], signal.SIGKILL)
            time.sleep(0.05)
        assert killed is not None, "no task seen running"
        stdout, stderr = camp.communicate(timeout=300)
        assert camp.returncode == 0, stderr
        res = json.loads(stdout)
        assert res["engine"]["scheduler"] == address
        rows = res["bags"]
        assert len(rows) == 3 and all(r["error"] is None for r in rows), [r["error"] for r in rows]
        assert all(r["worker"] != killed for r in rows)
        _plain(inputs[0], tmp_path / "plain")
        for r in rows:
            _same_outputs(r["output"], tmp_path / "plain")
        client.close()
    finally:
        if camp is not None and camp.poll() is None:
            camp.kill()
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=30)


@pytest.mark.process
@pytest.mark.slow
def test_names_of_the_campaigns_own_files(tmp_path):
    """A bag named outputs.parquet.mcap gets a folder of its own name (outputs.parquet-bag),
    never the campaign's outputs.parquet; a folder named campaign.json in --out is refused
    in one line before any work (it crashed the campaign after all of it)."""
    from rotor_pendulum_ros.campaign import expand_inputs

    src = tmp_path / "in"
    src.mkdir()
    short_bag(tmp_path / "b", n=8)
    (mcap,) = [f for f in os.listdir(tmp_path / "b") if f.endswith(".mcap")]
    shutil.copy(tmp_path / "b" / mcap, src / "outputs.parquet.mcap")
    ((name, _),) = expand_inputs([str(src / "outputs.parquet.mcap")])
    assert name == "outputs.parquet-bag"
    out = tmp_path / "out"
    (out / "campaign.json").mkdir(parents=True)
    r = run("campaign", str(src), "--out", str(out), "--workers", "1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "campaign.json" in r.stderr and (out / "campaign.json").is_dir()
    assert sorted(os.listdir(out)) == ["campaign.json"]  # no work was done


@pytest.mark.process
@pytest.mark.slow
def test_a_time_limit_stops_a_replay_and_a_campaigns_bag(tmp_path):
    """``--time-limit S``: a replay still running after S seconds stops with one line and
    exit 2, its outputs marked partial in its manifest (a rerun with --force replaces
    them); in a campaign the bag's row says so and nothing of it is installed.  A limit of
    1 ns has passed by the first check (the first natural frequencies, or the 64th
    message) on any machine, however fast."""
    from rotor_pendulum_ros.campaign import replay_task
    from rotor_pendulum_ros.core.estimator import Estimator
    from rotor_pendulum_ros.io.safe import MANIFEST

    from helpers import paper_config

    out = tmp_path / "r"
    r = run("replay", SAMPLE, "--out", str(out), "--no-plots", "--time-limit", "1e-9")
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert "time limit of 1e-09 s" in line and "partial" in line
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["files"]["replay.csv"] == "partial"
    again = run("replay", SAMPLE, "--out", str(out), "--no-plots", "--force", "--json")
    assert again.returncode == 0, again.stderr
    assert run("replay", SAMPLE, "--out", str(out), "--time-limit", "0").returncode == 2
    est = Estimator(paper_config("paper_table2_spherical"))
    camp = tmp_path / "c"
    camp.mkdir()
    row = replay_task("sample", SAMPLE, est.config, est.settings, str(camp), plots=False,
                      time_limit=1e-9)
    assert "time limit of 1e-09 s" in row["error"] and row["computed"] == 0
    assert os.listdir(camp) == [] or not (camp / "sample").exists()
