"""The spinetwin binary: staged for Ray's runtime environment, run as a task."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import ray

#: Where the binary lies inside the staged working directory.
STAGED_BINARY = "bin/spinetwin"


class SpinetwinError(RuntimeError):
    """The binary refused its input or failed on it: not retried (it would fail again)."""

    def __init__(self, args: list[str], code: int, stderr: str):
        self.args_run = args
        self.code = code
        self.stderr = stderr
        super().__init__(self.message())

    def __reduce__(self):
        # Ray sends a task's error to the driver pickled: rebuild it from its fields.
        return (SpinetwinError, (self.args_run, self.code, self.stderr))

    def message(self) -> str:
        """The command and the last lines of what the binary said."""
        tail = self.stderr.strip().splitlines()[-8:]
        return f"spinetwin {' '.join(self.args_run)} exited with {self.code}:\n" + "\n".join(tail)


class WorkerLost(RuntimeError):
    """The binary was killed (a signal, the node going away): Ray retries the task."""


def file_digest(path: Path) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def stage(binary: Path, files: dict[str, Path]) -> Path:
    """A folder holding the binary (stripped of debug symbols where `strip` can, so
    that every node downloads tens of MB, not hundreds) and the input files under the
    names given; Ray ships it to every worker as the tasks' working directory."""
    binary = Path(binary)
    if not binary.is_file():
        raise FileNotFoundError(f"no spinetwin binary at {binary} (build it: cargo build --release)")
    out = Path(tempfile.mkdtemp(prefix="spinetwin-ray-"))
    dest = out / STAGED_BINARY
    dest.parent.mkdir(parents=True)
    strip = shutil.which("strip")
    stripped = False
    if strip:
        stripped = subprocess.run(
            [strip, "-o", str(dest), str(binary)], capture_output=True
        ).returncode == 0
    if not stripped:
        shutil.copy2(binary, dest)
    dest.chmod(0o755)
    for name, src in files.items():
        target = out / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    return out


def run(args: list[str], stdin: str | None = None, cwd: str | None = None) -> str:
    """Run the staged binary (from the task's working directory) and return its
    standard output; a refusal raises SpinetwinError, a kill WorkerLost."""
    exe = Path(STAGED_BINARY).resolve()
    if not os.access(exe, os.X_OK):
        # Some packagers drop the executable bit when they unpack the working dir.
        exe.chmod(0o755)
    p = subprocess.run(
        [str(exe), *args],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=cwd,
    )
    if p.returncode < 0:
        raise WorkerLost(f"spinetwin {' '.join(args)} was killed by signal {-p.returncode}")
    if p.returncode != 0:
        raise SpinetwinError(args, p.returncode, p.stderr)
    return p.stdout


#: A worker process that dies is retried by Ray (max_retries); a binary killed under a
#: task is retried too (WorkerLost); a refusal (SpinetwinError) is not.
RETRIES = 3


@ray.remote(max_retries=RETRIES, retry_exceptions=[WorkerLost])
def run_task(args: list[str], stdin: str | None = None) -> str:
    """`run` as a Ray task (one CPU)."""
    return run(args, stdin)
