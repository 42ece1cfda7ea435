"""The README's Python example runs as written, and its CLI examples name real commands."""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

README = Path(__file__).resolve().parent.parent / "README.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_python_example_runs(capsys) -> None:  # type: ignore[no-untyped-def]
    (code,) = blocks("python")
    namespace: dict[str, object] = {}
    exec(compile(code, str(README), "exec"), namespace)
    out = capsys.readouterr().out.split()
    assert out == ["True", out[1], "True", "True"], out
    assert namespace["positions"].shape == (50, 25, 3)  # type: ignore[attr-defined]


def test_cli_examples_are_real_commands() -> None:
    from swarmchoreo.cli import app

    runner = CliRunner()
    for block in blocks("sh"):
        for line in block.splitlines():
            words = line.split("#")[0].split()
            if not words or words[0] != "swarmchoreo":
                continue
            sub = words[1:3] if words[1] == "bench" else words[1:2]
            result = runner.invoke(app, [*sub, "--help"])
            assert result.exit_code == 0, (line, result.stdout)
