"""The binary under test; each test starts a local Ray cluster of 2 CPUs (`CPUS`)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spinetwin_ray import session  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
#: The local cluster of every test: 2 CPUs, as CI has.
CPUS = 2


@pytest.fixture(scope="session")
def binary() -> Path:
    b = Path(os.environ.get("SPINETWIN_BIN", REPO / "target" / "release" / "spinetwin")).resolve()
    assert b.is_file(), f"build the binary first (cargo build --release): {b}"
    return b
