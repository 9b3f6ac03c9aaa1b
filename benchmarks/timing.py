"""Timing helper shared by the benchmark scripts."""

import statistics
import time


def per_step(func, steps, repeats=5):
    """Median over ``repeats`` of the mean time per call of ``func(k)``, k in range(steps) [us]."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            func(k)
        samples.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(samples)
