"""A cohort evaluated on Ray equals `spinetwin evaluate` on the same cohort; a re-run
skips what is done; a killed worker's task is retried."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

from conftest import CPUS
from spinetwin_ray.evaluate import EvaluateJob, evaluate
from spinetwin_ray.session import cluster

SEED = 1603  # the tests' cohort (README, "Default gains")
# The oracle localizer keeps the test short; `--localizer model` travels the same way.
PATIENTS = 4
FILES = ["patients.md", "patients.csv", "curves.csv", "distributions.svg", "success.svg"]


def _csv_without_wall_time(path: Path) -> list[dict]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert rows, f"{path} has no rows"
    for r in rows:
        r.pop("wall_time_s")
    return rows


def _assert_same_outputs(direct: Path, cluster: Path) -> None:
    for name in FILES:
        assert (cluster / name).is_file(), f"the Ray run wrote no {name}"
    # Wall time is the only column that differs between two runs of the same scans.
    a, b = _csv_without_wall_time(direct / "patients.csv"), _csv_without_wall_time(cluster / "patients.csv")
    assert a == b
    for name in ["patients.md", "curves.csv", "distributions.svg", "success.svg"]:
        assert (direct / name).read_bytes() == (cluster / name).read_bytes(), name


def test_cohort_equals_single_machine(tmp_path, binary, capfd):
    direct = tmp_path / "direct"
    subprocess.run(
        [str(binary), "evaluate", "--cohort", str(PATIENTS), "--cohort-seed", str(SEED),
         "--localizer", "oracle", "--out", str(direct)],
        check=True, capture_output=True, timeout=600,
    )
    job = EvaluateJob(PATIENTS, SEED, tmp_path / "ray", localizer="oracle")
    with cluster(binary, job.inputs(), num_cpus=CPUS):
        evaluate(job, binary)
    _assert_same_outputs(direct, tmp_path / "ray")
    rows = sorted((tmp_path / "ray.work" / "rows").rglob("patient-*.jsonl"))
    assert len(rows) == PATIENTS
    stamps = [r.stat().st_mtime_ns for r in rows]
    capfd.readouterr()

    # A re-run scans nothing: every row is taken from the cache, untouched.
    again = EvaluateJob(PATIENTS, SEED, tmp_path / "again", localizer="oracle", work=tmp_path / "ray.work")
    with cluster(binary, again.inputs(), num_cpus=CPUS):
        evaluate(again, binary)
    assert f"{PATIENTS}/{PATIENTS} ({PATIENTS} already done)" in capfd.readouterr().err
    assert [r.stat().st_mtime_ns for r in rows] == stamps
    _assert_same_outputs(direct, tmp_path / "again")


def test_killed_worker_is_retried(tmp_path, binary):
    # A binary that is killed (SIGKILL) the first time it is run, then works.
    marker = tmp_path / "killed-once"
    flaky = tmp_path / "flaky-spinetwin"
    flaky.write_text(
        "#!/bin/sh\n"
        f'if [ ! -e "{marker}" ]; then touch "{marker}"; kill -9 $$; fi\n'
        f'exec "{binary}" "$@"\n'
    )
    flaky.chmod(0o755)
    out = tmp_path / "out"
    job = EvaluateJob(1, SEED, out, localizer="oracle")
    with cluster(flaky, job.inputs(), num_cpus=CPUS):
        evaluate(job, flaky)
    assert marker.exists(), "the first run was not made"
    assert len(_csv_without_wall_time(out / "patients.csv")) == 1
