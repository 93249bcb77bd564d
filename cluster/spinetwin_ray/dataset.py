"""`spinetwin dataset` over a generated cohort, one Ray task per patient.

Each task renders one patient's sweeps (`spinetwin dataset --patients I`). By default
the task returns its folder as a tar archive through Ray's object store, so no shared
file system is needed; with `shared=True` the task writes straight into the work
folder, which every node must then see at the same path (NFS, a cluster volume). Each
finished patient is a folder under the work folder, renamed into place only when whole,
so a re-run renders only what is missing. At the end the folder `out` is assembled
exactly as `spinetwin dataset` writes it: `frames/`, `patients/` and one manifest,
`labels.jsonl`, in the cohort's order. The images are synthetic.
"""

from __future__ import annotations

import io
import os
import shutil
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

import ray

from . import binary as sb
from .cache import Progress, key, write_atomic


@dataclass
class DatasetJob:
    """What to render (the options of `spinetwin dataset` that a cluster run takes)."""

    cohort: int
    cohort_seed: int
    out: Path
    step_mm: float = 0.4
    work: Path | None = None
    shared: bool = False

    def inputs(self) -> dict[str, Path]:
        """The files every worker needs besides the binary: none."""
        return {}

    def work_dir(self) -> Path:
        return self.work or self.out.with_name(self.out.name + ".work")


def _options(job: DatasetJob, index: int) -> list[str]:
    return [
        "dataset", "--cohort", str(job.cohort), "--cohort-seed", str(job.cohort_seed),
        "--step-mm", repr(job.step_mm), "--patients", str(index),
    ]


@ray.remote(max_retries=sb.RETRIES, retry_exceptions=[sb.WorkerLost])
def render_patient(options: list[str], shared_dir: str | None) -> bytes | None:
    """Render one patient; its folder as a tar archive, or written to `shared_dir`."""
    if shared_dir is not None:
        tmp = Path(shared_dir + f".tmp-{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        sb.run([*options, "--out", str(tmp)])
        os.replace(tmp, shared_dir)
        return None
    with tempfile.TemporaryDirectory(prefix="spinetwin-dataset-") as t:
        part = Path(t) / "part"
        sb.run([*options, "--out", str(part)])
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w") as tar:
            tar.add(part, arcname=".")
        return buf.getvalue()


def _unpack(data: bytes, dest: Path) -> None:
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
        tar.extractall(tmp, filter="data")
    os.replace(tmp, dest)


def _place(src: Path, dst: Path) -> None:
    """A hard link where the file system allows (no second copy of the frames), else a copy."""
    if dst.exists():
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def dataset(job: DatasetJob, binary: Path) -> Path:
    """Render every patient not yet in the work folder, then assemble `job.out`. Ray must
    be running (`session.cluster`). Returns `job.out`."""
    binary = Path(binary).resolve()
    settings = key({"binary": sb.file_digest(binary), "step_mm": job.step_mm})
    parts = (job.work_dir() / "parts" / f"seed-{job.cohort_seed}" / settings).resolve()
    part = lambda i: parts / f"patient-{i:06d}"  # noqa: E731
    missing = [i for i in range(job.cohort) if not (part(i) / "labels.jsonl").is_file()]
    progress = Progress("dataset: patients", job.cohort, job.cohort - len(missing))
    if missing:
        parts.mkdir(parents=True, exist_ok=True)
        pending = {
            render_patient.remote(
                _options(job, i), str(part(i)) if job.shared else None
            ): i
            for i in missing
        }
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                i = pending.pop(ref)
                data = ray.get(ref)
                if data is not None:
                    _unpack(data, part(i))
                progress.step()
    # Assemble: the frames and patient files of every part, one manifest in order.
    for sub in ("frames", "patients"):
        (job.out / sub).mkdir(parents=True, exist_ok=True)
    labels = []
    for i in range(job.cohort):
        for sub in ("frames", "patients"):
            for f in sorted((part(i) / sub).iterdir()):
                _place(f, job.out / sub / f.name)
        labels.append((part(i) / "labels.jsonl").read_text())
    write_atomic(job.out / "labels.jsonl", "".join(labels))
    frames = sum(len(t.splitlines()) for t in labels)
    print(f"{frames} frames (synthetic images) of {job.cohort} patients and {job.out / 'labels.jsonl'} written")
    return job.out
