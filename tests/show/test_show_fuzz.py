"""Robustness: mutated and random show files give a located ShowFileError or a valid show, never
another exception."""

from __future__ import annotations

import random
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmchoreo as sc
from swarmchoreo.show import loads_show
from swarmchoreo.show.loader import _decode

EXAMPLES = sorted((Path(__file__).parents[2] / "examples").glob("*.yaml"))


def _mutate(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    op = rng.randrange(4)
    i = rng.randrange(len(lines))
    if op == 0:
        del lines[i]
    elif op == 1 and lines[i]:
        j = rng.randrange(len(lines[i]))
        lines[i] = lines[i][:j] + rng.choice('-:[]{},0.9 #&*!x\t"\'') + lines[i][j + 1:]
    elif op == 2:
        lines.insert(i, lines[rng.randrange(len(lines))])
    else:
        lines[i] = lines[i].replace("1", "-1", 1).replace("0.", "1e9", 1)
    return "\n".join(lines) + "\n"


def test_mutated_examples_fail_cleanly() -> None:
    rng = random.Random(1234)
    texts = [p.read_text() for p in EXAMPLES]
    failures = 0
    for _ in range(300):
        text = _mutate(rng.choice(texts), rng)
        try:
            show = loads_show(text, file="mutant.yaml")
        except sc.ShowFileError as exc:
            failures += 1
            assert exc.file == "mutant.yaml"
            assert exc.line is not None and 1 <= exc.line <= text.count("\n") + 1
        else:
            assert show.n_drones == len(show.primitives()[0].points)
    assert failures > 50  # the mutations do break files


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_random_bytes_fail_cleanly(data: bytes) -> None:
    try:
        text = _decode(data, "junk.yaml")
        loads_show(text, file="junk.yaml")
    except sc.ShowFileError as exc:
        assert exc.file == "junk.yaml"
        assert exc.line is not None


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(alphabet=st.sampled_from(list("ab:-[]{}&*!,\n #'\"0123456789.<|>%@`")), max_size=200))
def test_random_yaml_like_text_fails_cleanly(text: str) -> None:
    try:
        loads_show(text, file="junk.yaml")
    except sc.ShowFileError as exc:
        assert exc.line is not None
