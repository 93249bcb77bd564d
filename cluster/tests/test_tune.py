"""A few Ray Tune trials over a space file write gains that `spinetwin scan --gains`
takes; the start trial's objective is the number `spinetwin tune` computes for it."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from conftest import CPUS
from spinetwin_ray.search import TuneJob, run_tune
from spinetwin_ray.session import cluster

REPO = Path(__file__).resolve().parents[2]
SEED, PATIENTS = 1603, 2


def test_tune_writes_gains_scan_accepts(tmp_path, binary):
    space = Path(__file__).with_name("small-space.toml")
    out = tmp_path / "tune"
    job = TuneJob(space, PATIENTS, SEED, budget=4, out=out)
    with cluster(binary, job.inputs(), num_cpus=CPUS):
        best = run_tune(job, binary)
    trials = [json.loads(l) for l in (out / "trials.jsonl").read_text().splitlines()]
    assert len(trials) == 4
    assert best["objective"] is not None, "no feasible candidate among the trials"
    gains = out / "gains.toml"
    assert gains.is_file()
    assert "best" in (out / "report.md").read_text()

    # The in-process tuner's start evaluation on the same cohort: the same objective.
    local = tmp_path / "local"
    subprocess.run(
        [str(binary), "tune", "--cohort", str(PATIENTS), "--cohort-seed", str(SEED),
         "--space", str(space), "--budget", "1", "--out", str(local / "gains.toml")],
        check=True, capture_output=True, timeout=600,
    )
    first = json.loads((local / "results.jsonl").read_text().splitlines()[0])
    assert first["generation"] == 0
    start = json.loads(subprocess.run(
        [str(binary), "tune", "start"], input=json.dumps({"space": str(space), "cohort_seed": SEED}),
        capture_output=True, text=True, check=True).stdout)["values"]
    start_trial = [t for t in trials if t["values"] == start]
    assert start_trial, f"no trial at the start point {start}"
    assert abs(start_trial[0]["score"] - first["score"]) < 1e-9

    # A re-run scans no (candidate, patient) pair it has: the start is the first trial
    # again, its results come from the cache, untouched.
    cached = sorted((tmp_path / "tune.work" / "objective").rglob("patient-*.json"))
    assert len(cached) == PATIENTS * len({json.dumps(t["values"], sort_keys=True) for t in trials})
    stamps = {p: p.stat().st_mtime_ns for p in cached}
    again = TuneJob(space, PATIENTS, SEED, budget=1, out=tmp_path / "again", work=tmp_path / "tune.work")
    with cluster(binary, again.inputs(), num_cpus=CPUS):
        run_tune(again, binary)
    assert sorted((tmp_path / "tune.work" / "objective").rglob("patient-*.json")) == cached
    assert {p: p.stat().st_mtime_ns for p in cached} == stamps

    # The gains file is one `spinetwin scan --gains` accepts.
    short = tmp_path / "short.toml"
    short.write_text((REPO / "scenarios" / "mild.toml").read_text().replace(
        'top = "T1"', 'top = "T1"\nlength_mm = 60', 1))
    scan = subprocess.run(
        [str(binary), "scan", "--quiet", "--scenario", str(short), "--gains", str(gains),
         "--out", str(tmp_path / "scan")],
        capture_output=True, text=True, timeout=600,
    )
    assert scan.returncode == 0, scan.stderr
