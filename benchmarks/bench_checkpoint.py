"""The cost of checkpoints and of the review scene, on the run the user waits for.

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_checkpoint.py [--stop-time 2000] [--repeats 3]

Runs paper-attitude-ar through the master (in this process, the FMUs from the cache, an MCAP log
each time) for ``--stop-time`` s, alternating, ``--repeats`` times each:

- no checkpoints (the baseline),
- a checkpoint every 100 s (the issue's case) and every 600 s (the default for runs of an hour
  or more),
- no checkpoints and no review scene (``[log] scene = false``): what /scene and the attitude
  error cost.

Prints per case the best and median whole-run time (set-up included), the ratio of the medians to
the baseline (target: checkpoints every 100 s within 1.1x), the time spent writing the
checkpoints, their number and their mean size in the log.
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path


def one_run(folder, stop_time, every, scene, index):
    from cosim.runtime.checkpoint import Checkpoints
    from cosim.runtime.master import run
    from cosim.runtime.mcapread import read_log
    from cosim.runtime.scenario import load

    sc = load("paper-attitude-ar", stop_time=stop_time)
    if not scene:
        sc.scene = False
    hook = Checkpoints(every) if every else None
    out = Path(folder) / f"run_{index}.mcap"
    t0 = time.perf_counter()
    run(sc, out, say=lambda line: None, checkpoints=hook)
    seconds = time.perf_counter() - t0
    sizes = [len(a.data) for a in read_log(out).attachments] if hook else []
    out.unlink()
    return seconds, (hook.seconds if hook else 0.0), sizes


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=2000.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cases = [("no checkpoints (baseline)", 0.0, True), ("checkpoint every 100 s", 100.0, True),
             ("checkpoint every 600 s", 600.0, True), ("no checkpoints, no scene", 0.0, False)]
    times = {name: [] for name, _, _ in cases}
    writing = {name: [] for name, _, _ in cases}
    sizes = {name: [] for name, _, _ in cases}
    with tempfile.TemporaryDirectory(prefix="bench_checkpoint_") as folder:
        one_run(folder, 10.0, 0.0, True, -1)              # the FMUs built or found in the cache
        for r in range(args.repeats):
            for i, (name, every, scene) in enumerate(cases):
                seconds, spent, size = one_run(folder, args.stop_time, every, scene, i)
                times[name].append(seconds)
                writing[name].append(spent)
                sizes[name] = size
    base = statistics.median(times[cases[0][0]])
    print(f"paper-attitude-ar, {args.stop_time:g} s, {args.repeats} runs of each case "
          "(alternating), whole run incl. set-up and log:")
    print(f"{'case':28s} {'best s':>8s} {'median s':>9s} {'ratio':>7s} {'writing s':>10s} "
          f"{'checkpoints':>12s} {'mean kB':>8s}")
    for name, _, _ in cases:
        med = statistics.median(times[name])
        n = len(sizes[name])
        mean_kb = statistics.mean(sizes[name]) / 1e3 if n else 0.0
        print(f"{name:28s} {min(times[name]):8.2f} {med:9.2f} {med / base:7.3f} "
              f"{statistics.median(writing[name]):10.3f} {n:12d} {mean_kb:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
