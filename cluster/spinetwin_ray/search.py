"""`spinetwin tune` on Ray Tune: Optuna's CMA-ES sampler over the same search-space
file and the same objective.

The binary keeps the objective in one place: `spinetwin tune objective` scans one
candidate on one generated patient and scores it exactly as `spinetwin tune` does,
`tune score` makes the cohort's objective of the patients' results, `tune start` gives
the start point, `tune gains` writes the winner as the file `scan --gains` takes. Each
Ray Tune trial is one candidate; it sends one Ray task per patient, so a cohort of 500
spreads over the cluster, and caches each (candidate, patient) result under the work
folder, so a re-run (or a candidate met twice) does not scan it again.

Optuna's CMA-ES searches the same unit cube as the in-process optimiser (each parameter
mapped to [0, 1], log scale where the space says so), starts at the start gains with the
space's `sigma`, `population` and `seed`. It is another implementation of CMA-ES, and
Ray Tune runs trials concurrently, so its candidates are not the in-process run's: the
objective of each candidate is the same number, the path of the search is not.
"""

from __future__ import annotations

import json
import math
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import ray
from ray import tune

from . import binary as sb
from .cache import key, write_atomic


@dataclass
class TuneJob:
    """A tuning run: the space file, the training cohort and the budget."""

    space: Path
    cohort: int
    cohort_seed: int
    budget: int
    out: Path
    start: Path | None = None
    work: Path | None = None
    max_concurrent: int | None = None

    def inputs(self) -> dict[str, Path]:
        """The files every worker needs, by their name in the working directory."""
        files = {"inputs/space.toml": Path(self.space)}
        if self.start:
            files["inputs/start.toml"] = Path(self.start)
        return files

    def work_dir(self) -> Path:
        return self.work or self.out.with_name(self.out.name + ".work")


def _candidate(job: TuneJob, values: dict, patient: int | None = None, local: bool = False) -> dict:
    """The JSON `spinetwin tune objective | start | gains` read: with the staged input
    files on workers, the user's files (`local`) on this machine."""
    space = str(Path(job.space).resolve()) if local else "inputs/space.toml"
    c = {"space": space, "cohort_seed": job.cohort_seed, "values": values}
    if job.start:
        c["start"] = str(Path(job.start).resolve()) if local else "inputs/start.toml"
    if patient is not None:
        c["patient"] = patient
    return c


@ray.remote(max_retries=sb.RETRIES, retry_exceptions=[sb.WorkerLost])
def objective_task(candidate: dict) -> dict:
    """One candidate on one patient, as `spinetwin tune` scores it."""
    return json.loads(sb.run(["tune", "objective"], stdin=json.dumps(candidate)))


@ray.remote(num_cpus=0, max_retries=sb.RETRIES, retry_exceptions=[sb.WorkerLost])
def score_task(request: dict) -> dict:
    """The cohort's objective and the optimiser's score of the patients' results."""
    return json.loads(sb.run(["tune", "score"], stdin=json.dumps(request)))


def _local(binary: Path, args: list[str], request: dict) -> str:
    """The binary on this machine, JSON on its standard input."""
    import subprocess

    p = subprocess.run([str(binary), *args], input=json.dumps(request), capture_output=True, text=True)
    if p.returncode != 0:
        raise sb.SpinetwinError(args, p.returncode, p.stderr)
    return p.stdout


def param_space(space: dict) -> dict:
    """Ray Tune's search space from the space file's `[[param]]` tables."""
    out = {}
    for p in space["param"]:
        lo, hi = float(p["min"]), float(p["max"])
        log = p.get("scale", "linear") == "log"
        out[p["name"]] = tune.loguniform(lo, hi) if log else tune.uniform(lo, hi)
    return out


def run_tune(job: TuneJob, binary: Path) -> dict:
    """Tune; writes `out/gains.toml` (the best feasible candidate), `out/trials.jsonl`
    and `out/report.md`. Ray must be running with `job.inputs()` staged (`session.cluster`). Returns the best trial's record, or
    one with `"objective": None` when no candidate was feasible."""
    from optuna.samplers import CmaEsSampler
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    binary = Path(binary).resolve()
    space_text = Path(job.space).read_text()
    space = tomllib.loads(space_text)
    names = [p["name"] for p in space["param"]]
    start = json.loads(_local(binary, ["tune", "start"], _candidate(job, {}, local=True)))["values"]
    settings = key(
        {
            "binary": sb.file_digest(binary),
            "space": space_text,
            "start": Path(job.start).read_text() if job.start else None,
        }
    )
    cache = (job.work_dir() / "objective" / f"seed-{job.cohort_seed}" / settings).resolve()
    job.out.mkdir(parents=True, exist_ok=True)

    def trial(config: dict) -> None:
        values = {n: float(config[n]) for n in names}
        cand = cache / key({"values": {n: repr(v) for n, v in values.items()}})
        results: dict[int, dict] = {}
        for i in range(job.cohort):
            f = cand / f"patient-{i:06d}.json"
            if f.is_file():
                results[i] = json.loads(f.read_text())
        refs = {
            objective_task.options(scheduling_strategy="DEFAULT").remote(_candidate(job, values, i)): i
            for i in range(job.cohort)
            if i not in results
        }
        for ref, i in refs.items():
            results[i] = ray.get(ref)
            write_atomic(cand / f"patient-{i:06d}.json", json.dumps(results[i]))
        ordered = [results[i] for i in range(job.cohort)]
        s = ray.get(
            score_task.options(scheduling_strategy="DEFAULT").remote(
                {"space": "inputs/space.toml", "results": ordered}
            )
        )
        tune.report(
            {
                "score": s["score"],
                "objective": s["objective"] if s["objective"] is not None else math.nan,
                "feasible_scans": s["feasible"],
                "scans": s["scans"],
            }
        )

    with warnings.catch_warnings():
        # x0 and sigma0 are deprecated in Optuna 4.9 in favour of warm starts from
        # earlier studies; they are what reproduces the in-process start.
        warnings.simplefilter("ignore", FutureWarning)
        sampler = CmaEsSampler(
            x0=start,
            sigma0=float(space.get("sigma", 0.3)),
            popsize=space.get("population"),
            seed=int(space.get("seed", 0)),
        )
    search = OptunaSearch(sampler=sampler, metric="score", mode="min", points_to_evaluate=[start])
    concurrent = job.max_concurrent or space.get("population") or 4
    # A trial only waits for its patients' tasks: it holds no CPU (Ray needs some
    # resource in its bundle: 1 MiB of memory), and its tasks are scheduled outside its
    # placement group ("DEFAULT"), so the cluster's CPUs go to the scans.
    tuner = tune.Tuner(
        tune.with_resources(trial, {"cpu": 0, "memory": 1 << 20}),
        param_space=param_space(space),
        tune_config=tune.TuneConfig(
            search_alg=ConcurrencyLimiter(search, max_concurrent=concurrent),
            num_samples=job.budget,
        ),
        run_config=tune.RunConfig(
            name="spinetwin-tune",
            storage_path=str((job.work_dir() / "ray_results").resolve()),
            verbose=1,
        ),
    )
    grid = tuner.fit()
    records = []
    for r in grid:
        if r.error or not r.metrics:
            raise RuntimeError(f"a trial failed: {r.error}")
        o = r.metrics.get("objective")
        records.append(
            {
                "values": {n: float(r.config[n]) for n in names},
                "objective": None if o is None or math.isnan(o) else o,
                "score": r.metrics["score"],
                "feasible_scans": r.metrics["feasible_scans"],
                "scans": r.metrics["scans"],
            }
        )
    write_atomic(job.out / "trials.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    feasible = [r for r in records if r["objective"] is not None]
    start_rec = next((r for r in records if r["values"] == {n: float(start[n]) for n in names}), None)
    best = min(feasible, key=lambda r: r["objective"]) if feasible else None
    lines = [
        "# Tuning on Ray Tune (simulated scans, oracle localizer)\n",
        f"Space `{job.space}`, {job.cohort} generated patients of seed {job.cohort_seed}, "
        f"{len(records)} candidates, Optuna's CMA-ES sampler.\n",
        "| | objective | score | feasible scans |",
        "|---|---|---|---|",
    ]
    for label, r in [("start", start_rec), ("best", best)]:
        if r:
            o = "infeasible" if r["objective"] is None else f"{r['objective']:.4f}"
            lines.append(f"| {label} | {o} | {r['score']:.4f} | {r['feasible_scans']}/{r['scans']} |")
    if best:
        lines.append("\n| parameter | start | best |\n|---|---|---|")
        for n in names:
            lines.append(f"| {n} | {start[n]:.6g} | {best['values'][n]:.6g} |")
        _local(binary, ["tune", "gains", "--out", str((job.out / "gains.toml").resolve())],
               _candidate(job, best["values"], local=True))
        lines.append(f"\nBest gains: `gains.toml` (use with `spinetwin scan --gains`).")
    else:
        lines.append("\nNo feasible candidate: no gains written.")
    write_atomic(job.out / "report.md", "\n".join(lines) + "\n")
    return best or {"objective": None}
