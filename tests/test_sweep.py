"""Belt-drive sweeps on Dask: a 2-worker local cluster gives the serial table, a worker killed
mid-sweep loses no point, a resumed sweep computes only what is missing (or failed), a failing
point is retried, then reported with its error, and a slack point is a regime, not a failure.
Real FMUs, a real LocalCluster, no mocks."""

from __future__ import annotations

import csv
import os
import shutil
import signal

import pytest

from viscostring.studies.belt import BeltStudyConfig, resonance_sweep
from viscostring.studies.sweep import STATUS_FAILED, STATUS_OK

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')

#: 1700 rpm sits on the drive's rotational resonance: the belt goes slack, a physical regime
#: (recorded, not retried). 100 rpm is a real failure: the crank speed fluctuation
#: eps_idle (rpm_idle / rpm)^2 = 1.92 is not < 1, the drive refuses the point.
RPMS = [100.0, 1000.0, 1700.0, 2500.0, 4632.0, 5200.0, 5800.0]
SLACK_RPM = 1700.0
FAILING_RPM = 100.0
CONFIG = BeltStudyConfig(t_end=0.1, block=0.01)
IGNORED = ("wall_s", "worker")        # differ between runs by nature


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in IGNORED} for r in rows]


@pytest.fixture(scope="module")
def serial(belt_ssp, tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "serial.csv"
    report = resonance_sweep(belt_ssp, CONFIG, RPMS, path, scheduler="serial", retries=1, progress=False)
    return report


def test_serial_sweep_reports_every_point_and_retries_the_failure(serial):
    rows = {r["rpm"]: r for r in serial.rows}
    assert sorted(rows) == sorted(RPMS), f"table rows {sorted(rows)}, expected every point {RPMS}"
    bad = rows[FAILING_RPM]
    assert bad["status"] == STATUS_FAILED and bad["attempts"] == 2, \
        f"the failing point should fail after 1 retry: status {bad['status']}, attempts {bad['attempts']}"
    assert "eps" in bad["error"] and "must be < 1" in bad["error"], f"error text: {bad['error']!r}"
    slack = rows[SLACK_RPM]
    assert slack["status"] == STATUS_OK and slack["attempts"] == 1 and slack["regime"] == "slack", slack
    assert slack["regime_span"] == "tight" and slack["regime_value"] < -800.0, slack
    for rpm, r in rows.items():
        if rpm not in (SLACK_RPM, FAILING_RPM):
            assert r["status"] == STATUS_OK and r["attempts"] == 1, f"{rpm} rpm: {r['status']} {r['error']}"
            assert r["regime"] == "taut" and r["tight_peak_1_m"] > 0.0, f"{rpm} rpm: no amplitude"
    with open(serial.path, newline="") as fh:
        file_rows = list(csv.DictReader(fh))
    assert [float(r["rpm"]) for r in file_rows] == RPMS, "the CSV holds one row per point, in order"


def test_local_cluster_gives_the_serial_table(belt_ssp, serial, tmp_path):
    report = resonance_sweep(belt_ssp, CONFIG, RPMS, tmp_path / "dask.csv", n_workers=2, retries=1,
                             progress=False)
    assert report.n_workers == 2, f"expected a 2-worker local cluster, got {report.n_workers}"
    assert comparable(report.rows) == comparable(serial.rows), "Dask table differs from the serial one"
    assert len({r["worker"] for r in report.rows if r["status"] == STATUS_OK}) == 2, \
        "both workers should have computed points"


def test_killing_a_worker_that_holds_a_task_loses_no_point(belt_ssp, serial, tmp_path):
    """After the first result, ask the scheduler which worker is processing a point, kill that
    worker's process (SIGKILL) and check that the table still holds every point, as serial."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)                  # worker address -> process id
        killed = []

        def kill_a_busy_worker(row):
            if killed:
                return
            processing = client.processing()          # worker address -> keys it holds
            busy = [addr for addr, keys in processing.items() if keys]
            assert busy, f"after the first result no worker holds a point: {processing}"
            victim = busy[0]
            os.kill(pids[victim], signal.SIGKILL)
            killed.append((victim, list(processing[victim])))

        # an existing cluster, reached by its scheduler address (as a remote one would be)
        report = resonance_sweep(belt_ssp, CONFIG, RPMS, tmp_path / "killed.csv",
                                 scheduler=cluster.scheduler_address, retries=1, progress=False,
                                 on_result=kill_a_busy_worker)
    assert killed and killed[0][1], f"no worker holding a task was killed: {killed}"
    # A point whose worker died is rescheduled by Dask (attempts 1) or, when the loss reaches its
    # future, resubmitted by the runner (attempts 2); either way its numbers are the serial ones.
    for row, ref in zip(report.rows, serial.rows):
        assert row["attempts"] in (ref["attempts"], ref["attempts"] + 1), (row["rpm"], row["attempts"])
    strip = lambda rows: [{k: v for k, v in r.items() if k != "attempts"} for r in comparable(rows)]
    assert strip(report.rows) == strip(serial.rows), \
        "after a worker was killed the table must still hold every point with the serial values"


def test_resume_computes_only_missing_and_failed_points(belt_ssp, serial, tmp_path):
    path = tmp_path / "resume.csv"
    shutil.copy(serial.path, path)
    shutil.copy(serial.path.with_name(serial.path.name + ".meta.json"),
                path.with_name(path.name + ".meta.json"))
    with open(path) as fh:
        lines = fh.readlines()
    dropped = [1000.0, 5200.0]
    kept = [ln for ln in lines if not any(ln.startswith(f"{r!r},") for r in dropped)]
    assert len(kept) == len(lines) - 2
    with open(path, "w") as fh:
        fh.writelines(kept)
        fh.write("5800.0,ok,1,,0.1")            # a row cut off by an interrupted write
    report = resonance_sweep(belt_ssp, CONFIG, RPMS, path, scheduler="serial", retries=0, progress=False)
    computed = sorted(p["rpm"] for p in report.computed)
    assert computed == sorted(dropped + [FAILING_RPM]), \
        f"resumed sweep computed {computed}; expected only the missing {dropped} and the failed {FAILING_RPM}"
    assert sorted(p["rpm"] for p in report.reused) == [SLACK_RPM, 2500.0, 4632.0, 5800.0]
    assert comparable(report.rows)[1] == comparable(serial.rows)[1]     # 1000 rpm, recomputed
    ok = [r for r in comparable(report.rows) if r["status"] == STATUS_OK]
    assert ok == [r for r in comparable(serial.rows) if r["status"] == STATUS_OK], \
        "the resumed table differs from the uninterrupted one"


def test_resume_refuses_a_differently_configured_study(belt_ssp, serial, tmp_path):
    path = tmp_path / "other.csv"
    shutil.copy(serial.path, path)
    shutil.copy(serial.path.with_name(serial.path.name + ".meta.json"),
                path.with_name(path.name + ".meta.json"))
    other = BeltStudyConfig(t_end=0.2, block=0.01)
    with pytest.raises(ValueError, match="different settings"):
        resonance_sweep(belt_ssp, other, RPMS, path, scheduler="serial", progress=False)
