"""Where a campaign run's time goes in a Dask worker, against the same run in this process.

    ALBEDO_COSIM_DATA=DIR python benchmarks/bench_worker_run.py [--repeats 4] [--workers 1]

One Table 6 run (``run_one`` of paper-attitude-ar, ``tam_css ar ekf photodiodes``, 1000 s, no
file), alternately in this process and on a local cluster of ``--workers`` workers (``reproduce``'s
``local_cluster``): per way the run's own seconds (``run_one``'s ``seconds``: load, set-up, 1000
steps, metrics) and, on the cluster, the wall time from submit to result (its difference: Dask's
scheduling and transport). Each worker's first run is printed apart (imports, FMU extraction, the
map read: what a process does once). With ``--workers 2`` two runs go at once, one per worker:
the two cores then are both busy, as in ``reproduce``. Also prints the threads numpy's OpenBLAS
uses in a worker and here.
"""

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _blas_threads():
    import ctypes
    import glob

    import numpy as np

    where = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for path in glob.glob(os.path.join(where, "libscipy_openblas*.so*")):
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
                     "openblas_get_num_threads"):
            if hasattr(lib, name):
                return int(getattr(lib, name)())
    return None


def _env():
    return {"OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
            "openblas threads": _blas_threads(), "pid": os.getpid()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=4)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()

    from distributed import Client

    from cosim.analysis.montecarlo import local_cluster, run_one, run_seed
    from cosim.analysis.reproduce import maps_or_exit
    from cosim.analysis.tables import table5_case_overrides
    from cosim.runtime.scenario import load

    maps_or_exit("bench_worker_run.py")
    sc = load("paper-attitude-ar")
    overrides = table5_case_overrides(("tam_css", "ar", "ekf", "photodiodes"))
    seeds = [run_seed(1, i) for i in range(args.repeats * args.workers + args.workers)]
    here, first_here = [], run_one(sc.text, str(sc.path), seeds[0], overrides, 1000.0)["seconds"]
    cluster = local_cluster(args.workers)
    client = Client(cluster)
    try:
        print("here:", _env())
        for worker, env in client.run(_env).items():
            print("worker:", env)
        first, own, wall = [], [], []
        for k in range(args.repeats + 1):
            batch = seeds[k * args.workers:(k + 1) * args.workers]
            t0 = time.perf_counter()
            futures = [client.submit(run_one, sc.text, str(sc.path), s, overrides, 1000.0,
                                     pure=False) for s in batch]
            results = client.gather(futures)
            elapsed = time.perf_counter() - t0
            (first if k == 0 else own).extend(r["seconds"] for r in results)
            if k:
                wall.append(elapsed)
                here.append(run_one(sc.text, str(sc.path), batch[0], overrides, 1000.0)["seconds"])
    finally:
        client.close()
        cluster.close()

    def stats(values):
        return f"best {min(values):.3f} s, median {statistics.median(values):.3f} s"

    print(f"first run: here {first_here:.3f} s; in the workers "
          f"{', '.join(f'{s:.3f}' for s in first)} s")
    print(f"this process, alone:        {stats(here)} ({len(here)} runs)")
    print(f"in a worker, its own time:  {stats(own)} ({len(own)} runs, {args.workers} at once)")
    print(f"submit to result, a batch:  {stats(wall)}")


if __name__ == "__main__":
    main()
