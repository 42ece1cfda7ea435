"""Fixtures shared by the whole test tree."""

from __future__ import annotations

from collections.abc import Callable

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
