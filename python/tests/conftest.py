"""Fixtures: the `crank` command built from the same core (the reference every result is
compared with), and helpers to run it."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
from pathlib import Path
from typing import Any, List

import pytest

PYTHON_DIR = Path(__file__).resolve().parents[1]
REPO = PYTHON_DIR.parent
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(autouse=True)
def sigint_raises_keyboard_interrupt():
    """Python's own SIGINT handler during each test: a process started in the background by a
    non-interactive shell inherits SIGINT ignored, and then `_thread.interrupt_main` (what the
    Ctrl-C tests send) raises nothing. Restored afterwards."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def _build_cli() -> Path:
    """Builds `crank` (release) into python/target, one job, as ci.sh does."""
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("no `crank` binary (set CRANK_BIN) and no cargo to build one")
    target = Path(os.environ.get("CARGO_TARGET_DIR", PYTHON_DIR / "target"))
    env = dict(os.environ, CARGO_TARGET_DIR=str(target))
    env.setdefault("CARGO_BUILD_JOBS", "1")
    subprocess.run(
        [cargo, "build", "--release", "--locked", "--bin", "crank", "--manifest-path", str(REPO / "Cargo.toml")],
        check=True,
        env=env,
    )
    return target / "release" / "crank"


@pytest.fixture(scope="session")
def crank_bin() -> Path:
    """The `crank` binary: $CRANK_BIN, or built from the repository's core."""
    given = os.environ.get("CRANK_BIN")
    if given:
        path = Path(given)
        assert path.is_file(), f"CRANK_BIN={given} is not a file"
        return path
    return _build_cli()


@pytest.fixture(scope="session")
def crank(crank_bin: Path):
    """Runs `crank ARGS` in the repository root; returns its stdout (fails on a non-zero exit)."""

    def run(*args: str, cwd: Path = REPO) -> str:
        p = subprocess.run([str(crank_bin), *args], cwd=cwd, capture_output=True, text=True)
        assert p.returncode == 0, f"crank {' '.join(args)} failed:\n{p.stderr}"
        return p.stdout

    return run


@pytest.fixture(scope="session")
def crank_json(crank):
    def run(*args: str) -> Any:
        return json.loads(crank(*args, "--json"))

    return run


@pytest.fixture
def in_repo(monkeypatch):
    """Runs the test in the repository root (study files name paths relative to it)."""
    monkeypatch.chdir(REPO)
    return REPO


def close(a: Any, b: Any, rel: float = 1e-12, path: str = "") -> List[str]:
    """Differences between two JSON-like values (numbers to `rel`, NaN equal to None, which is
    how JSON writes it); empty if they agree."""
    if isinstance(a, bool) or isinstance(b, bool):
        return [] if a == b else [f"{path}: {a!r} != {b!r}"]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if math.isnan(a) and math.isnan(b) or a == b:
            return []
        if abs(a - b) <= rel * max(abs(a), abs(b)):
            return []
        return [f"{path}: {a!r} != {b!r}"]
    if a is None or b is None:
        num = a if b is None else b
        ok = a is b or (isinstance(num, float) and math.isnan(num))
        return [] if ok else [f"{path}: {a!r} != {b!r}"]
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(a)} != {sorted(b)}"]
        return [d for k in a for d in close(a[k], b[k], rel, f"{path}.{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in close(x, y, rel, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]
