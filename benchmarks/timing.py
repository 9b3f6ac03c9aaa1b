"""Timing helpers shared by the benchmark scripts."""

import statistics
import time


def _samples(func, steps, repeats):
    """Mean time per call of ``func(k)``, k in range(steps) [us], for each of ``repeats`` runs."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            func(k)
        samples.append((time.perf_counter() - t0) / steps * 1e6)
    return samples


def per_step(func, steps, repeats=5):
    """Median over ``repeats`` of the mean time per call of ``func(k)``, k in range(steps) [us]."""
    return statistics.median(_samples(func, steps, repeats))


def per_step_spread(func, steps, repeats=11):
    """(best, median) over ``repeats`` of the mean time per call of ``func(k)`` [us]. On a shared
    machine the best repeat is the one least disturbed by other processes (the convention of
    Python's timeit); the median shows how much the disturbance costs."""
    samples = _samples(func, steps, repeats)
    return min(samples), statistics.median(samples)
