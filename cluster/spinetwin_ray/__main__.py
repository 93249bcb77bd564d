"""`python -m spinetwin_ray evaluate | dataset | tune`: the spinetwin commands on Ray."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import session


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--address", help="a running Ray cluster (`auto`, `ray://HOST:10001`); default: start one here")
    p.add_argument("--num-cpus", type=int, help="CPUs of the local cluster (default: all)")
    p.add_argument("--binary", help="the spinetwin binary (default: $SPINETWIN_BIN, the PATH, target/release)")
    p.add_argument("--work", type=Path, help="cache of finished work (default: OUT.work beside --out)")
    p.add_argument("--cohort", type=int, required=True, help="generated patients")
    p.add_argument("--out", type=Path, required=True, help="output folder")


def main(argv: list[str] | None = None) -> int:
    """Run a command; 0 done, 1 an error (the binary's message shown), 2 no feasible
    candidate (tune)."""
    import ray

    from .binary import SpinetwinError

    try:
        return _main(argv)
    except (SpinetwinError, ray.exceptions.RayTaskError) as e:
        # A task's error arrives wrapped by Ray, with the worker's traceback: show the
        # binary's own message.
        cause = getattr(e, "cause", e)
        text = cause.message() if isinstance(cause, SpinetwinError) else str(e)
        print(f"error: {text}", file=sys.stderr)
    return 1


def _main(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(prog="python -m spinetwin_ray", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    e = sub.add_parser("evaluate", help="spinetwin evaluate over a generated cohort, a task per patient")
    _common(e)
    e.add_argument("--cohort-seed", type=int, default=1602, help="1602 validation (default), 1601 training, 1603 tests")
    e.add_argument("--localizer", choices=["oracle", "model"])
    e.add_argument("--model", type=Path)
    e.add_argument("--gains", type=Path)
    e.add_argument("--single-rate", action="store_true")
    d = sub.add_parser("dataset", help="spinetwin dataset over a generated cohort, a task per patient")
    _common(d)
    d.add_argument("--cohort-seed", type=int, default=1)
    d.add_argument("--step-mm", type=float, default=0.4)
    d.add_argument("--shared", action="store_true",
                   help="workers write straight into --work, a folder every node sees at the same path")
    t = sub.add_parser("tune", help="spinetwin tune's objective on Ray Tune with Optuna's CMA-ES")
    _common(t)
    t.add_argument("--cohort-seed", type=int, default=1601, help="the training cohort (default 1601)")
    t.add_argument("--space", type=Path, required=True)
    t.add_argument("--start", type=Path)
    t.add_argument("--budget", type=int, default=48, help="candidates (trials)")
    t.add_argument("--max-concurrent", type=int, help="trials at once (default: the space's population)")
    a = ap.parse_args(argv)
    if a.cohort <= 0:
        ap.error("--cohort must be at least 1")
    binary = session.find_binary(a.binary)
    if not binary.is_file():
        ap.error(f"no spinetwin binary at {binary}: build it (cargo build --release) or give --binary")
    for f in [getattr(a, n, None) for n in ("model", "gains", "space", "start")]:
        if f is not None and not f.is_file():
            ap.error(f"{f}: no such file")
    if a.command == "evaluate":
        from .evaluate import EvaluateJob, evaluate

        job = EvaluateJob(a.cohort, a.cohort_seed, a.out, a.localizer, a.model, a.gains,
                          a.single_rate, a.work)
        with session.cluster(binary, job.inputs(), a.address, a.num_cpus):
            evaluate(job, binary)
    elif a.command == "dataset":
        from .dataset import DatasetJob, dataset

        if not a.step_mm > 0:
            ap.error("--step-mm must be above 0")
        job = DatasetJob(a.cohort, a.cohort_seed, a.out, a.step_mm, a.work, a.shared)
        with session.cluster(binary, job.inputs(), a.address, a.num_cpus):
            dataset(job, binary)
    else:
        from .search import TuneJob, run_tune

        job = TuneJob(a.space, a.cohort, a.cohort_seed, a.budget, a.out, a.start, a.work,
                      a.max_concurrent)
        with session.cluster(binary, job.inputs(), a.address, a.num_cpus):
            best = run_tune(job, binary)
        if best.get("objective") is None:
            print("no feasible candidate: no gains written", file=sys.stderr)
            return 2
        print(f"best objective {best['objective']:.4f}; gains: {a.out / 'gains.toml'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
