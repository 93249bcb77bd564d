"""`spinetwin evaluate` over a generated cohort, one Ray task per patient.

Each task scans one patient (`spinetwin evaluate --patients I --rows-out ...`) and
returns its row; rows are cached under the work folder, keyed by the patient's seed
and index and by everything the scan depends on (the binary, the localizer, the model
and gains files), so a re-run scans only what is missing. The tables and figures are
then made by the binary itself (`evaluate --from-rows`), so they are the very tables a
single-machine `spinetwin evaluate` writes for the same seeds.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import ray

from . import binary as sb
from .cache import Progress, key, write_atomic


@dataclass
class EvaluateJob:
    """What to evaluate (the options of `spinetwin evaluate` that a cluster run takes)."""

    cohort: int
    cohort_seed: int
    out: Path
    localizer: str | None = None
    model: Path | None = None
    gains: Path | None = None
    single_rate: bool = False
    work: Path | None = None

    def scan_options(self, model: str | None, gains: str | None) -> list[str]:
        """The options every patient's scan takes, with the model and gains files at
        the paths given (staged on workers, the user's on the driver)."""
        a = ["--cohort", str(self.cohort), "--cohort-seed", str(self.cohort_seed)]
        if self.localizer:
            a += ["--localizer", self.localizer]
        if model:
            a += ["--model", model]
        if gains:
            a += ["--gains", gains]
        if self.single_rate:
            a += ["--single-rate"]
        return a

    def inputs(self) -> dict[str, Path]:
        """The files every worker needs, by their name in the working directory."""
        files = {}
        if self.model:
            files["inputs/model.onnx"] = Path(self.model)
        if self.gains:
            files["inputs/gains.toml"] = Path(self.gains)
        return files

    def work_dir(self) -> Path:
        return self.work or self.out.with_name(self.out.name + ".work")


@ray.remote(max_retries=sb.RETRIES, retry_exceptions=[sb.WorkerLost])
def scan_patient(options: list[str], index: int) -> str:
    """One patient's evaluation row (a JSON line), scanned in the staged binary."""
    with tempfile.TemporaryDirectory(prefix="spinetwin-eval-") as tmp:
        rows = Path(tmp) / "rows.jsonl"
        sb.run(
            ["evaluate", *options, "--patients", str(index), "--rows-out", str(rows),
             "--out", str(Path(tmp) / "out")]
        )
        return rows.read_text()


def evaluate(job: EvaluateJob, binary: Path) -> Path:
    """Scan every patient not yet cached, then write the tables into `job.out` with the
    binary's own aggregation. Ray must be running with `job.inputs()` staged beside the
    binary (`session.cluster`). Returns `job.out`."""
    binary = Path(binary).resolve()
    settings = key(
        {
            "binary": sb.file_digest(binary),
            "localizer": job.localizer,
            "model": sb.file_digest(Path(job.model)) if job.model else None,
            "gains": sb.file_digest(Path(job.gains)) if job.gains else None,
            "single_rate": job.single_rate,
        }
    )
    rows_dir = job.work_dir() / "rows" / f"seed-{job.cohort_seed}" / settings
    row_file = lambda i: rows_dir / f"patient-{i:06d}.jsonl"  # noqa: E731
    missing = [i for i in range(job.cohort) if not row_file(i).is_file()]
    progress = Progress("evaluate: patients", job.cohort, job.cohort - len(missing))
    if missing:
        options = job.scan_options(
            "inputs/model.onnx" if job.model else None,
            "inputs/gains.toml" if job.gains else None,
        )
        pending = {
            scan_patient.remote(options, i): i for i in missing
        }
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                i = pending.pop(ref)
                write_atomic(row_file(i), ray.get(ref))
                progress.step()
    # One file of every row, in the cohort's order (a command line of 10^4 paths would not do).
    combined = rows_dir / f"cohort-{job.cohort}.jsonl"
    write_atomic(combined, "".join(row_file(i).read_text() for i in range(job.cohort)))
    options = job.scan_options(
        str(job.model) if job.model else None, str(job.gains) if job.gains else None
    )
    subprocess.run(
        [str(binary), "evaluate", *options, "--out", str(job.out), "--from-rows", str(combined)],
        check=True,
    )
    return job.out
