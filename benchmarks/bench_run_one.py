"""One Monte Carlo run of a Table 6 case three ways, alternating in one process (a warm worker).

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_run_one.py
        [--case tam_css,ar,ekf,photodiodes] [--repeats 5] [--stop-time 1000]

- ``read back``: a log file written and read back whole for the metrics (run_one before issue 24's
  campaign work);
- ``kept``: the log file written, the metrics from the summary topics' bytes kept as written
  (``master.run(keep=...)``);
- ``no file``: nothing written, only the summary topics encoded, in memory (``run_one`` now,
  when no log is kept).

Prints each way's run time (set-up, steps and metrics) and its stepping loop, best and median.
"""

import argparse
import os
import statistics
import tempfile
import time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="tam_css,ar,ekf,photodiodes",
                        help="sensors,correction,method,css_measurement of reproduce's Table 6")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--stop-time", type=float, default=1000.0)
    args = parser.parse_args()
    from cosim.analysis.evaluate import summary_topics
    from cosim.analysis.montecarlo import run_metrics
    from cosim.analysis.tables import CORRECTIONS, table5_case_overrides
    from cosim.runtime.master import run
    from cosim.runtime.mcapread import read_log
    from cosim.runtime.scenario import apply_overrides, load

    case = tuple(args.case.split(","))
    base = load(CORRECTIONS[case[1]][0])
    overrides = table5_case_overrides(case)
    ways = {"read back": [], "kept": [], "no file": []}
    folder = tempfile.mkdtemp(prefix="bench_run_one_")
    for i in range(args.repeats + 1):               # the first round warms the process
        for way, rows in ways.items():
            sc = apply_overrides(load(base.path, seed=11 + i, stop_time=args.stop_time),
                                 list(overrides))
            sc.scene = False
            path = os.path.join(folder, f"{i}-{len(rows)}.mcap")
            t0 = time.perf_counter()
            if way == "read back":
                summary = run(sc, path, say=lambda line: None)
                run_metrics(read_log(path), sc.stop_time)
            else:
                summary = run(sc, None if way == "no file" else path, say=lambda line: None,
                              keep=summary_topics)
                run_metrics(summary.log, sc.stop_time)
            if i:
                rows.append((time.perf_counter() - t0, summary.loop_seconds))
            if os.path.exists(path):
                os.unlink(path)
    os.rmdir(folder)
    print(f"{' '.join(case)}, {args.stop_time:g} s, {args.repeats} repeats alternating")
    for way, rows in ways.items():
        whole, loop = [r[0] for r in rows], [r[1] for r in rows]
        print(f"  {way:10s} run {min(whole):.3f} s best, {statistics.median(whole):.3f} median; "
              f"loop {min(loop):.3f} best, {statistics.median(loop):.3f} median; "
              f"outside the loop {min(w - l for w, l in rows):.3f} s best")


if __name__ == "__main__":
    main()
