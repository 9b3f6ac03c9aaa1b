"""Campaign speed: a 6-run campaign on 1 and on 2 local Dask workers (issue 7: >= 1.5x).

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_montecarlo.py [--stop-time 1000]
"""

import argparse
import shutil
import tempfile
import time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-attitude-ar")
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--stop-time", type=float, default=1000.0)
    args = parser.parse_args()
    from cosim.analysis.montecarlo import run_campaign

    seconds = {}
    for workers in (1, 2):
        out = tempfile.mkdtemp(prefix="bench_mc_")
        t0 = time.perf_counter()
        summary = run_campaign(args.scenario, args.runs, out, workers=workers, master_seed=1,
                               stop_time=args.stop_time)
        seconds[workers] = time.perf_counter() - t0
        shutil.rmtree(out, ignore_errors=True)
        print(f"{workers} worker(s): {args.runs} runs of {args.stop_time:g} s in "
              f"{seconds[workers]:.1f} s ({summary['ok']} ok)")
    print(f"speed-up with 2 workers: {seconds[1] / seconds[2]:.2f}x (target >= 1.5x)")


if __name__ == "__main__":
    main()
