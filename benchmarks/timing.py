"""Timing helpers shared by the benchmark scripts."""

import importlib
import os
import shutil
import statistics
import sys
import tempfile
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


def alternating(func_a, func_b, steps, repeats=11):
    """(best, median) [us] of the mean time per call of each of two functions ``func(k)``, their
    repeats alternating so that both see the same load."""
    a, b = [], []
    for _ in range(repeats):
        for func, out in ((func_a, a), (func_b, b)):
            out.extend(_samples(func, steps, 1))
    return (min(a), statistics.median(a)), (min(b), statistics.median(b))


def baseline_copy(checkout, prefix):
    """Import ``checkout``/fmus as a private package ``fmus_baseline`` (a copy under a new
    temporary folder named by ``prefix``, on sys.path); returns (the package, the folder), the
    folder for the caller to remove."""
    where = tempfile.mkdtemp(prefix=prefix)
    shutil.copytree(os.path.join(checkout, "fmus"), os.path.join(where, "fmus_baseline"),
                    ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, where)
    return importlib.import_module("fmus_baseline"), where
