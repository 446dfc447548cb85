"""The DEM queues (scripts/queue_core*.txt): every line names a scene of its tier's catalogue, and no run is queued
twice (on one core or both), so a typo never silently skips a run (runq.sh marks it FAILED and moves on)."""

from __future__ import annotations

from pathlib import Path

import pytest

from bidiseg.dem.catalogue import catalogue

QUEUES = sorted((Path(__file__).parents[1] / "scripts").glob("queue_core*.txt"))


def _lines(q: Path) -> list[tuple[str, str]]:
    rows = [ln.split() for ln in q.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert all(len(r) == 2 for r in rows), f"{q.name}: each line is 'TIER SCENE'"
    return [(r[0], r[1]) for r in rows]


@pytest.mark.skipif(not QUEUES, reason="no queue files")
def test_every_queued_run_is_in_its_catalogue():
    for q in QUEUES:
        for tier, name in _lines(q):
            assert name in catalogue(tier), f"{q.name}: {name!r} is not a {tier} scene"


@pytest.mark.skipif(not QUEUES, reason="no queue files")
def test_no_run_is_queued_twice():
    seen: dict[tuple[str, str], str] = {}
    for q in QUEUES:
        for row in _lines(q):
            assert row not in seen, f"{' '.join(row)} is queued in {seen.get(row)} and {q.name}"
            seen[row] = q.name
