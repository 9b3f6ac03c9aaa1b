"""Table 6's Monte Carlo as ``reproduce`` runs it, a few runs per case, and what ``--runs R`` costs.

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_campaign.py [--runs 4]
        [--workers 2] [--extrapolate 100] [--only TEXT]

Runs the 17 campaigns of ``reproduce``'s Table 6 (cosim/analysis/reproduce.py TABLE6_CASES, the
same scenarios, overrides and master seed) with ``--runs`` runs each, on one local Dask cluster of
``--workers`` single-threaded workers shared by all of them (as ``_table6`` does), and prints per
case the wall time and each run's own time (``run_one``'s ``seconds``: load, set-up, 1000 steps,
metrics). The extrapolation to ``--extrapolate`` runs is an estimate, not a measurement: per case
the measured overhead (its wall time less its runs' seconds over the workers) plus the mean warm
run's seconds (a worker's first run, which imports and loads what the others reuse, left out)
times the runs over the workers, summed, plus the cluster's start. Run it with another
checkout's Python (e.g. ``../main/.venv/bin/python benchmarks/bench_campaign.py``) to measure that
checkout: the script imports ``cosim`` from the interpreter's installation.
"""

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--extrapolate", type=int, default=100)
    parser.add_argument("--only", help="only the cases whose name contains this text")
    args = parser.parse_args()

    import cosim
    from distributed import Client

    from cosim.analysis.montecarlo import local_cluster, run_campaign
    from cosim.analysis.reproduce import TABLE6_CASES
    from cosim.analysis.tables import CORRECTIONS, table5_case_overrides

    cases = [c for c in TABLE6_CASES if not args.only or args.only in " ".join(c)]
    print(f"cosim from {Path(cosim.__file__).parent}; {len(cases)} case(s), {args.runs} runs each, "
          f"{args.workers} workers")
    folder = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    started = time.perf_counter()
    cluster = local_cluster(args.workers)
    client = Client(cluster)
    cluster_s = time.perf_counter() - started
    total = estimate = 0.0
    seen, cold, all_warm = set(), [], []          # a worker's first run imports and loads what the rest reuse
    try:
        for case in cases:
            out = folder / "_".join(case)
            t0 = time.perf_counter()
            summary = run_campaign(CORRECTIONS[case[1]][0], args.runs, out, master_seed=1,
                                   overrides=table5_case_overrides(case), client=client)
            wall = time.perf_counter() - t0
            records = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("run_*.json"))]
            seconds, warm = [r["seconds"] for r in records], []
            for r in records:
                if r["pid"] in seen:
                    warm.append(r["seconds"])
                else:
                    seen.add(r["pid"])
                    cold.append(r["seconds"])
            all_warm += warm
            mean = sum(warm or seconds) / len(warm or seconds)
            overhead = max(0.0, wall - sum(seconds) / args.workers)
            guess = overhead + mean * args.extrapolate / args.workers
            total += wall
            estimate += guess
            print(f"{' '.join(case):40s} wall {wall:6.1f} s  runs {summary['ok']}/{args.runs}  "
                  f"run {mean:5.2f} s warm mean (min {min(seconds):.2f}, max {max(seconds):.2f})  "
                  f"overhead {overhead:4.1f} s  -> {args.extrapolate} runs ~{guess / 60:5.1f} min")
    finally:
        client.close()
        cluster.close()
        shutil.rmtree(folder, ignore_errors=True)
    print(f"cluster start {cluster_s:.1f} s; each worker's first run {', '.join(f'{s:.2f}' for s in cold)} s "
          f"(their excess over a warm run counted once in the estimate); all cases {total:.1f} s wall "
          f"for {args.runs} runs each")
    if all_warm:                    # the first runs' extra time, once per worker
        estimate += max(0.0, sum(cold) - len(cold) * sum(all_warm) / len(all_warm)) / args.workers
    print(f"extrapolated (an estimate, not measured): --runs {args.extrapolate} on {args.workers} "
          f"workers ~{(estimate + cluster_s) / 60:.1f} min for Table 6's Monte Carlo")


if __name__ == "__main__":
    main()
