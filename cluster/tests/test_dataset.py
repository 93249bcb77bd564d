"""A dataset rendered on Ray equals `spinetwin dataset` on the same cohort, byte for byte."""

from __future__ import annotations

import subprocess
from pathlib import Path

from conftest import CPUS
from spinetwin_ray.dataset import DatasetJob, dataset
from spinetwin_ray.session import cluster

SEED, PATIENTS, STEP_MM = 7, 2, 6.0


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_dataset_equals_single_machine(tmp_path, binary):
    direct = tmp_path / "direct"
    subprocess.run(
        [str(binary), "dataset", "--cohort", str(PATIENTS), "--cohort-seed", str(SEED),
         "--step-mm", str(STEP_MM), "--out", str(direct)],
        check=True, capture_output=True, timeout=600,
    )
    want = _tree(direct)
    assert "labels.jsonl" in want and any(k.startswith("frames/") for k in want)
    with cluster(binary, {}, num_cpus=CPUS):
        for shared in (False, True):
            out = tmp_path / f"ray-shared-{shared}"
            dataset(DatasetJob(PATIENTS, SEED, out, STEP_MM, shared=shared), binary)
            got = _tree(out)
            assert sorted(got) == sorted(want)
            assert [k for k in want if got[k] != want[k]] == []
        # A re-run renders nothing: the finished parts are taken as they are.
        parts = sorted((tmp_path / "ray-shared-False.work" / "parts").rglob("labels.jsonl"))
        assert len(parts) == PATIENTS
        stamps = [p.stat().st_mtime_ns for p in parts]
        again = tmp_path / "again"
        dataset(DatasetJob(PATIENTS, SEED, again, STEP_MM, work=tmp_path / "ray-shared-False.work"), binary)
        assert [p.stat().st_mtime_ns for p in parts] == stamps
        assert _tree(again) == want
