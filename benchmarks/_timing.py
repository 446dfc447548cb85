"""Shared timing helper for the benchmark scripts."""

from __future__ import annotations

import time
from collections.abc import Callable


def best(f: Callable[[], object], n: int = 3) -> float:
    """Best wall time of n calls (the least disturbed by other load)."""
    t = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        t = min(t, time.perf_counter() - t0)
    return t
