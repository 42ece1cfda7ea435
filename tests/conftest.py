"""Fixtures shared by the whole test tree."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

# Numba caches compiled functions (librosa's beat tracker, the flight kernel) beside their sources.
# Processes that compile different signatures of one function at the same time can leave its cache
# index pointing at another signature's code (a segmentation fault on the next load), so each test
# worker keeps a cache of its own. Set before anything imports numba.
if os.environ.get("PYTEST_XDIST_WORKER") and "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = str(
        Path(__file__).resolve().parents[1] / ".pytest_cache" / "numba" / os.environ["PYTEST_XDIST_WORKER"]
    )

import pytest
from typer.testing import CliRunner

from swarmchoreo.cli import app


@pytest.fixture(scope="session")
def cli() -> Callable[..., tuple[int, str]]:
    """Run the ``swarmchoreo`` command in-process: ``cli("check", path)`` -> (exit code, stdout +
    stderr), asserting that no traceback reached the user."""
    runner = CliRunner()

    def invoke(*args: str) -> tuple[int, str]:
        result = runner.invoke(app, list(args))
        text = result.stdout + (result.stderr or "")
        assert "Traceback" not in text
        return result.exit_code, text

    return invoke
