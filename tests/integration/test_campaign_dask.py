"""Campaigns on a real Dask cluster on loopback: a `dask scheduler` process and two `dask
worker` processes (the scheduler's address from its scheduler file: no port is guessed).

- a 40-task plan campaign gives the same rows (every column but WALL_COLUMNS) on that
  cluster, on a LocalCluster and in-process;
- the client killed (SIGKILL) mid-campaign and run again runs only the missing tasks;
- a worker killed (kill -9) mid-campaign: the campaign completes, every task exactly once.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ecoswarm.campaign.execute import run_campaign
from ecoswarm.campaign.results import BATCH_GLOB, read_rows
from ecoswarm.campaign.spec import validate_spec
from ecoswarm.campaign.task import WALL_COLUMNS

REPO = Path(__file__).resolve().parents[2]
# 40 small, fast plan tasks: start-to-goal lines of 5-7 m, IRRTOPTACC and MINACC, without and
# with a sparse field of small circles (IRRT* in samples mode: deterministic)
SPEC = {
    "name": "dask-it", "kind": "plan", "repetitions": 10, "seed": 5, "time_limit_s": 60,
    "scenario": {"mission": "line", "length_m": [5.0, 7.0], "obstacle_size_m": [0.3, 0.6],
                 "obstacle_kind": "circle"},
    "options": {"irrt_samples": 20},
    "factors": {"planner": ["irrtoptacc", "minacc"], "obstacle_density": [0.0, 0.04]},
}


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO)}


def _comparable(directory: Path) -> dict[str, dict]:
    return {r["key"]: {k: v for k, v in r.items() if k not in WALL_COLUMNS}
            for r in read_rows(directory)}


def _raw_keys(directory: Path) -> list[str]:
    """Every key in every batch file (no de-duplication): what 'exactly once' is about."""
    return [k for f in sorted(directory.glob(BATCH_GLOB))
            for k in pq.read_table(f, columns=["key"]).column("key").to_pylist()]


def _log(path: Path) -> int:
    """A file descriptor for a child's stderr (the child keeps its copy)."""
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)


class Cluster:
    def __init__(self, tmp: Path) -> None:
        self.tmp, self.file = tmp, tmp / "scheduler.json"
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--dashboard-address", ":0", "--scheduler-file", str(self.file)],
            env=_env(), cwd=tmp, stdout=subprocess.DEVNULL, stderr=_log(tmp / "sched.log"))
        deadline = time.monotonic() + 60
        while not self.file.exists() or not self.file.read_text().strip():
            assert self.scheduler.poll() is None, (tmp / "sched.log").read_text()
            assert time.monotonic() < deadline, "scheduler did not start"
            time.sleep(0.2)
        self.address = json.loads(self.file.read_text())["address"]
        self.workers = [self.add_worker(f"w{i}") for i in range(2)]

    def add_worker(self, name: str) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
             str(self.file), "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", name,
             "--local-directory", str(self.tmp / name)],
            env=_env(), cwd=self.tmp, stdout=subprocess.DEVNULL,
            stderr=_log(self.tmp / f"{name}.log"))

    def wait_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(n, timeout=120)

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in [*self.workers, self.scheduler]:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    c = Cluster(tmp_path_factory.mktemp("dask"))
    try:
        c.wait_workers(2)
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """The in-process run (no Dask): the rows every distributed run must equal."""
    root = tmp_path_factory.mktemp("ref")
    run = run_campaign(validate_spec(SPEC), root, workers=0, progress=None)
    assert (run.total, run.ran, run.missing) == (40, 40, 0)
    rows = _comparable(run.directory)
    assert len(rows) == 40
    statuses = {r["status"] for r in rows.values()}
    assert "ok" in statuses  # the comparison is about real plans, not only failure rows
    assert sum(r["status"] == "ok" and r["planner"] == "irrtoptacc" and r["n_obstacles"]
               for r in rows.values()) >= 5  # IRRT* really sampled in some tasks
    return rows


def _campaign_cmd(spec_path: Path, root: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "ecoswarm.cli", "campaign", str(spec_path), "--results",
            str(root), *extra]


def _spec_file(tmp: Path, spec: dict = SPEC) -> Path:
    path = tmp / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def test_scheduler_and_two_workers_equal_in_process(cluster: Cluster, reference: dict,
                                                    tmp_path: Path) -> None:
    spec = validate_spec(SPEC)
    remote = run_campaign(spec, tmp_path, scheduler=cluster.address, progress=None)
    assert (remote.ran, remote.missing) == (40, 0)
    assert _comparable(remote.directory) == reference
    workers = {r["worker"] for r in read_rows(remote.directory)}
    assert len(workers) == 2 and "local" not in workers  # both worker processes ran tasks
    again = run_campaign(spec, tmp_path, scheduler=cluster.address, progress=None)
    assert (again.skipped, again.ran) == (40, 0)  # a finished campaign is not re-run


def test_local_cluster_equals_in_process(reference: dict, tmp_path: Path) -> None:
    local = run_campaign(validate_spec(SPEC), tmp_path, workers=2, progress=None)
    assert (local.ran, local.missing) == (40, 0)
    assert _comparable(local.directory) == reference
    assert len({r["worker"] for r in read_rows(local.directory)}) == 2


def _wait_rows(directory_root: Path, proc: subprocess.Popen, at_least: int) -> int:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        dirs = list(directory_root.glob("dask-it-*"))
        n = len(_raw_keys(dirs[0])) if dirs else 0
        if n >= at_least:
            return n
        assert proc.poll() is None, "the campaign ended before it could be interrupted"
        time.sleep(0.1)
    raise AssertionError(f"fewer than {at_least} rows after 120 s")


def test_killed_client_rerun_runs_only_the_missing(cluster: Cluster, reference: dict,
                                                   tmp_path: Path) -> None:
    spec_path, root = _spec_file(tmp_path), tmp_path / "results"
    proc = subprocess.Popen(_campaign_cmd(spec_path, root, "--scheduler", cluster.address,
                                          "--quiet"), env=_env(), cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_rows(root, proc, 1)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    directory = next(root.glob("dask-it-*"))
    before = _raw_keys(directory)
    assert 0 < len(before) < 40, f"{len(before)} rows: not mid-campaign"
    assert len(set(before)) == len(before)
    out = subprocess.run(_campaign_cmd(spec_path, root, "--scheduler", cluster.address,
                                       "--quiet"), env=_env(), cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    missing = 40 - len(before)
    assert f"40 tasks, {len(before)} already done, {missing} ran" in out.stdout, out.stdout
    after = _raw_keys(directory)
    assert len(after) == 40 and len(set(after)) == 40  # nothing duplicated, nothing lost
    assert after[:len(before)] == before  # the old batches untouched
    assert _comparable(directory) == reference


def test_worker_killed_mid_campaign_every_task_once(cluster: Cluster, reference: dict,
                                                   tmp_path: Path) -> None:
    spec_path, root = _spec_file(tmp_path), tmp_path / "results"
    proc = subprocess.Popen(_campaign_cmd(spec_path, root, "--scheduler", cluster.address,
                                          "--quiet"), env=_env(), cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_rows(root, proc, 1)
    victim = cluster.workers[0]
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait(30)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "40 tasks, 0 already done, 40 ran" in out and "0 missing" in out, out
    directory = next(root.glob("dask-it-*"))
    keys = _raw_keys(directory)
    assert len(keys) == 40 and len(set(keys)) == 40  # every task exactly once
    assert _comparable(directory) == reference


def _group_alive(pgid: int) -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid=,pgid="], capture_output=True, text=True).stdout
    return [int(p) for p, g in (line.split() for line in out.splitlines()) if int(g) == pgid]


def test_killed_local_cluster_client_leaves_no_workers_and_resumes(reference: dict,
                                                                   tmp_path: Path) -> None:
    """The default mode: the client owns a LocalCluster. SIGKILLed, its worker processes go
    too (no orphans left computing); the re-run runs only the missing tasks."""
    spec_path, root = _spec_file(tmp_path), tmp_path / "results"
    proc = subprocess.Popen(_campaign_cmd(spec_path, root, "--workers", "2", "--quiet"),
                            env=_env(), cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    _wait_rows(root, proc, 1)
    assert len(_group_alive(proc.pid)) > 1  # the client and its cluster's processes
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    deadline = time.monotonic() + 60
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert _group_alive(proc.pid) == [], "worker processes outlived their client"
    directory = next(root.glob("dask-it-*"))
    before = _raw_keys(directory)
    assert 0 < len(before) < 40
    out = subprocess.run(_campaign_cmd(spec_path, root, "--in-process", "--quiet"), env=_env(),
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert f"{len(before)} already done, {40 - len(before)} ran" in out.stdout, out.stdout
    after = _raw_keys(directory)
    assert len(after) == 40 and len(set(after)) == 40
    assert _comparable(directory) == reference
