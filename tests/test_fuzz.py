"""Fuzz the readers of user files (issue 12) with hypothesis: every outcome is exit 0, 1 or 2 with a message.

The shipped trees, configs (cells, connectors, jobs) and a recorded tick log are mutated in
their structure and their bytes by :func:`benchmarks.fuzz.mutate` -- driven here by a
hypothesis-controlled ``random.Random``, so a failure shrinks to few, small mutations -- and
read in a worker process under an address-space limit, each case bounded in time. Never exit
3, never a traceback, never a hang, never unbounded memory. A small count runs here; ``python
-m benchmarks.fuzz --n 2000`` runs many (see BENCHMARKS.md).
"""

from __future__ import annotations

import random
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ is a folder of the checkout, not an installed package
    sys.path.insert(0, str(ROOT))

from benchmarks import fuzz  # noqa: E402

CASES = 60
"""Hypothesis examples in CI (about 15 ms each once the worker is up)."""


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> list[fuzz.Seed]:
    """The corpus: shipped trees and configs, and a tick log recorded now."""
    return fuzz.corpus(tmp_path_factory.mktemp("fuzz"))


@pytest.fixture(scope="module")
def worker(seeds: list[fuzz.Seed]) -> Iterator[fuzz.Worker]:
    """One worker process for the module (replaced when a case hangs or kills it)."""
    log = next(s.data for s in seeds if s.kind == "ticklog")
    w = fuzz.Worker(timeout=10.0, memory_mb=2048, ticklog=log)
    w.start()
    yield w
    w.close()


def test_the_corpus_reads_cleanly(seeds: list[fuzz.Seed], worker: fuzz.Worker) -> None:
    assert {s.kind for s in seeds} == set(fuzz.KINDS)
    for seed in seeds:
        out = worker.run(fuzz.Case(seed, seed.data, ()))
        assert out.status == 0 and out.ok, (seed.name, out)


def test_a_case_that_hangs_or_eats_memory_is_a_finding_not_a_hang() -> None:
    w = fuzz.Worker(timeout=0.5, memory_mb=512, grace=0.5)
    try:
        hang = w.run(fuzz.Case(fuzz.Seed("selftest-hang", "x", b""), b"", ()))
        w.timeout = 30.0  # zeroing 512 MB takes a while on a loaded machine
        memory = w.run(fuzz.Case(fuzz.Seed("selftest-memory", "x", b""), b"", ()))  # in a fresh worker
    finally:
        w.close()
    assert hang.problem == "no answer in 1 s (a hang)" and w.restarts == 1
    assert memory.problem == "exit 3" and memory.message == "MemoryError"


@pytest.mark.parametrize(
    ("status", "message", "problem"),
    [
        (3, "pinsert: internal error: KeyError: 'id'", "exit 3"),
        (2, "", "exit 2 without a message"),
        (2, "Traceback (most recent call last):", "a traceback"),
        (2, "t.yaml:3:1: unknown key", ""),
        (2, "pinsert: --out x: cannot create", ""),
        (1, "", ""),
    ],
)
def test_judge(status: int, message: str, problem: str) -> None:
    assert fuzz.judge(status, message, 0.1, 10.0).problem == problem


@settings(max_examples=CASES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(rng=st.randoms(use_true_random=False), which=st.integers(min_value=0))
def test_mutated_files_exit_0_1_or_2_with_a_message(
    seeds: list[fuzz.Seed], worker: fuzz.Worker, rng: random.Random, which: int
) -> None:
    case = fuzz.mutate(rng, seeds[which % len(seeds)])
    out = worker.run(case, tick=rng.randint(0, 700))
    assert out.ok, f"{out.problem}: {case.label()}\n{out.message[-500:]}"


FINDINGS = ROOT / "tests" / "fixtures" / "fuzz"


@pytest.mark.parametrize(("kind", "name"), [
    ("connector", "connector_without_holes.yaml"),  # exit 3: ValueError: max() arg is an empty sequence
    ("connector", "connector_alias_bomb_in_a_hole.yaml"),  # a message of 216022 characters
    ("job", "job_alias_bomb_in_protrusion.yaml"),  # a message of 24110 characters
])
def test_findings_outside_the_loader(kind: str, name: str) -> None:
    status, message = fuzz.read_case(kind, FINDINGS / name, 0)
    out = fuzz.judge(status, message, 0.0, 10.0)
    assert out.ok, out.problem
