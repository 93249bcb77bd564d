"""Finished work on disk, keyed so that a re-run skips it and a changed input does not
reuse it: written atomically (temporary file, fsync, rename), so a crash never leaves a
half result that a re-run would take for a finished one."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path


def key(parts: dict) -> str:
    """A short stable hash of the settings a result depends on."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write `data` to `path` so that readers see the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


class Progress:
    """A one-line progress count on standard error: `label done/total (skipped)`."""

    def __init__(self, label: str, total: int, skipped: int = 0):
        self.label, self.total, self.skipped = label, total, skipped
        self.done = skipped
        self._tty = os.isatty(2)
        self.show()

    def step(self, n: int = 1) -> None:
        self.done += n
        self.show()

    def show(self) -> None:
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        line = (
            f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}"
            + (f" ({self.skipped} already done)" if self.skipped else "")
        )
        if self._tty:
            os.write(2, ("\r" + line + ("\n" if self.done >= self.total else "")).encode())
        elif self.done >= self.total or self.done == self.skipped:
            os.write(2, (line + "\n").encode())
