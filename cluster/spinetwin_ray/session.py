"""Joining a Ray cluster, or starting one on this machine."""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import ray

from .binary import stage

PACKAGE = Path(__file__).resolve().parent
REPO = PACKAGE.parent.parent


@contextmanager
def cluster(binary: Path, inputs: dict[str, Path], address: str | None = None,
            num_cpus: int | None = None):
    """Ray, initialised for one command: joins the cluster at `address` (`auto` for the
    one this node belongs to, `ray://HOST:10001` for a remote head), or starts a local
    one with `num_cpus`. The binary and the input files (staged, see `binary.stage`) are
    the job's runtime environment (`working_dir`, every task's current folder on every
    node), and this package travels with them (`py_modules`)."""
    staged = stage(binary, inputs)
    try:
        ray.init(
            address=address,
            num_cpus=num_cpus if address is None else None,
            runtime_env={"working_dir": str(staged), "py_modules": [str(PACKAGE)]},
            include_dashboard=False,
        )
        try:
            yield staged
        finally:
            ray.shutdown()
    finally:
        shutil.rmtree(staged, ignore_errors=True)


def find_binary(given: str | None) -> Path:
    """The spinetwin binary: `--binary`, else $SPINETWIN_BIN, else `spinetwin` on the
    PATH, else this checkout's release build."""
    for candidate in (given, os.environ.get("SPINETWIN_BIN"), shutil.which("spinetwin")):
        if candidate:
            return Path(candidate)
    return REPO / "target" / "release" / "spinetwin"
