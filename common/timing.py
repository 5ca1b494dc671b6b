"""Timing helpers for the benchmarks of every package (``interact bench ...``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def calls_per_second(fn: Callable[[], Any], seconds: float, warmup: int = 20) -> float:
    """How often ``fn`` runs per second, timed over about ``seconds`` after a warm-up."""
    for _ in range(warmup):
        fn()
    n, start = 0, time.perf_counter()
    while True:
        for _ in range(10):
            fn()
        n += 10
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return n / elapsed
