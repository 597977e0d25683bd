"""Campaigns on a real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1, started (and stopped) here; one worker killed mid-campaign; ``--resume`` after an
interruption; Ctrl-C on the embedded LocalCluster."""

import copy
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from gra_sil.campaign.engine import CampaignInterrupted, run_campaign
from gra_sil.campaign.results import read_results
from gra_sil.campaign.spec import CAMPAIGN_DIR, parse_spec
from graphrun import child_env

BIN = Path(sys.executable).parent
#: Rows of the first campaign, the reference of the next (the same runs, other workers).
_SHARED: dict = {}
#: The smoke campaign (20 runs, FTC and SOF, mixed faults and gust lengths) at 5 s a run.
SPEC = {**yaml.safe_load((CAMPAIGN_DIR / "smoke.yaml").read_text()), "duration": 5.0}
SPEC["axes"] = {**SPEC["axes"], "fault": [
    f if f == "none" else {**f, "start_time": min(float(str(f["start_time"]).split()[0]), 4.0)}
    for f in SPEC["axes"]["fault"]]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(cmd, log):
    env = {**child_env(), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` + two ``dask worker`` (no nanny: a killed worker stays dead)."""
    logs = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = {}
    with open(logs / "scheduler.log", "w") as log:
        procs["scheduler"] = _start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                                     "--port", str(port), "--dashboard-address", ":0"], log)
    for name in ("w1", "w2"):
        with open(logs / f"{name}.log", "w") as log:
            procs[name] = _start([str(BIN / "dask"), "worker", address, "--name", name,
                                  "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                                  "--no-dashboard"], log)
    try:
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            workers = {info["name"]: addr for addr, info in
                       client.scheduler_info()["workers"].items()}
        yield {"address": address, "procs": procs, "workers": workers, "logs": logs}
    finally:
        for proc in procs.values():
            _stop(proc)


def _rows(folder):
    return read_results(Path(folder) / "results.parquet")[1]


def _same(a, b):
    """Rows equal value for value (NaN equal to NaN)."""
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def _numbers(row):
    """A row without where and how long it ran."""
    return {k: v for k, v in row.items() if k not in ("worker", "wall_time", "cpu_time")}


def _check_complete(rows, n=20):
    assert sorted(r["run"] for r in rows) == list(range(n)), "every run exactly once"
    bad = [(r["run"], r.get("error")) for r in rows if r["status"] != "ok"]
    assert not bad


def test_resume_after_an_interruption_gives_every_row_once(cluster, tmp_path):
    campaign = parse_spec(copy.deepcopy(SPEC))
    seen = []

    def stop_after_six(row):
        seen.append(row["run"])
        if len(seen) == 6:
            raise KeyboardInterrupt

    with pytest.raises(CampaignInterrupted) as stop:
        run_campaign(campaign, tmp_path, scheduler=cluster["address"], progress=False,
                     on_row=stop_after_six, report=False)
    first = _rows(tmp_path)
    assert stop.value.summary.done == 6 and sorted(r["run"] for r in first) == sorted(seen)
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(SPEC))
    # The same spec from a file: the digest is the spec's contents, not where it came from.
    done = subprocess.run([str(BIN / "gra-sil"), "campaign", str(spec_file), "--out",
                           str(tmp_path), "--scheduler", cluster["address"], "--resume",
                           "--quiet"], env=child_env(), capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "14 ok, 0 failed, 0 lost (6 already complete)" in done.stdout
    rows = _rows(tmp_path)
    _check_complete(rows)
    by_run = {r["run"]: r for r in rows}
    assert all(_same(by_run[r["run"]], r) for r in first), "resume kept the rows it had"
    assert {r["worker"] for r in rows} == set(cluster["workers"].values())
    assert (tmp_path / "report.md").is_file() and (tmp_path / "envelopes.png").is_file()
    _SHARED["rows"] = rows  # the reference of the next test


def test_a_killed_worker_loses_no_run_and_changes_no_number(cluster, tmp_path):
    campaign = parse_spec(copy.deepcopy(SPEC))
    victim = cluster["procs"]["w2"]
    killed_at = []

    arrived = []

    def kill_halfway(row):
        arrived.append(row["run"])
        if len(arrived) == 10:
            os.killpg(victim.pid, signal.SIGKILL)
            killed_at.append(len(arrived))

    summary = run_campaign(campaign, tmp_path, scheduler=cluster["address"], progress=False,
                           on_row=kill_halfway, report=False)
    assert killed_at and victim.wait(timeout=10) == -signal.SIGKILL
    rows = _rows(tmp_path)
    _check_complete(rows)
    assert summary.ok == 20 and summary.lost == 0
    survivor = cluster["workers"]["w1"]
    assert sum(r["worker"] == survivor for r in rows) >= 10, "the rest ran on the survivor"
    reference = {r["run"]: r for r in _SHARED.get("rows", [])}
    if reference:  # the same runs, done by other workers in another order: the same numbers
        for r in rows:
            assert _same(_numbers(r), _numbers(reference[r["run"]]))


def test_ctrl_c_on_the_embedded_cluster_leaves_a_consistent_file(tmp_path):
    spec = {**copy.deepcopy(SPEC), "axes": {**SPEC["axes"], "gust.H": [19, 29, 49, 69, 89, 107]}}
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    with open(tmp_path / "campaign.log", "w") as log:
        proc = subprocess.Popen([str(BIN / "gra-sil"), "campaign", str(spec_file), "--out",
                                 str(out), "--workers", "2"], stdout=log, stderr=log,
                                env=child_env(), start_new_session=True)
        try:
            deadline = time.monotonic() + 120
            while not (out / "results.parquet").exists() and time.monotonic() < deadline:
                time.sleep(0.2)
            assert (out / "results.parquet").exists(), "no rows written within 120 s"
            children = _descendants(proc.pid)
            os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the group
            assert proc.wait(timeout=60) == 130
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    text = (tmp_path / "campaign.log").read_text()
    assert "interrupted after" in text and "Traceback" not in text, text[-3000:]
    rows = _rows(out)
    runs = [r["run"] for r in rows]
    assert 0 < len(runs) < 60 and len(set(runs)) == len(runs)
    assert all(r["status"] == "ok" for r in rows)
    time.sleep(1.0)
    assert not [p for p in children if Path(f"/proc/{p}").exists()], "workers left behind"


def _descendants(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        out += [int(k) for k in kids]
        todo += [int(k) for k in kids]
    return out
