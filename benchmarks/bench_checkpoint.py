"""The cost of checkpoints and of the review scene, on the run the user waits for.

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_checkpoint.py [--stop-time 2000] [--repeats 5]

Runs paper-attitude-ar through the master (in this process, the FMUs from the cache, an MCAP log
each time) for ``--stop-time`` s, alternating, ``--repeats`` times each:

- no checkpoints (the baseline),
- a checkpoint every 100 s (the issue's case) and every 600 s (the default's interval, for runs
  of an hour or more),
- no checkpoints and no review scene (``[log] scene = false``): what /scene and the attitude
  error cost.

Prints per case the best and median whole-run time (set-up included), as CPU time of this process
(the FMUs run in it: the measure the other users of the machine disturb least) and as wall time,
the ratio of the medians to the baseline (target: checkpoints every 100 s within 1.1x), and what
the checkpoints themselves took, timed inside the run: the digests of the FMUs and the scenario
at the set-up, the writing of the checkpoints, their number and mean size in the log.
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path


def one_run(folder, stop_time, every, scene, index):
    from cosim.runtime.master import run
    from cosim.runtime.mcapread import read_log
    from cosim.runtime.scenario import load

    sc = load("paper-attitude-ar", stop_time=stop_time)
    if not scene:
        sc.scene = False
    hook = _timed_class()(every) if every else None
    out = Path(folder) / f"run_{index}.mcap"
    wall, cpu = time.perf_counter(), time.process_time()
    run(sc, out, say=lambda line: None, checkpoints=hook)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    sizes = [len(a.data) for a in read_log(out).attachments] if hook else []
    out.unlink()
    spent = (hook.prepare_seconds, hook.seconds) if hook else (0.0, 0.0)
    return wall, cpu, spent, sizes


def _timed_class():
    from cosim.runtime.checkpoint import Checkpoints

    class Timed(Checkpoints):
        """Checkpoints that also time their set-up (the digests)."""
        prepare_seconds = 0.0

        def prepare(self, *args):
            started = time.perf_counter()
            super().prepare(*args)
            self.prepare_seconds = time.perf_counter() - started
    return Timed



def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=2000.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cases = [("no checkpoints (baseline)", 0.0, True), ("checkpoint every 100 s", 100.0, True),
             ("checkpoint every 600 s", 600.0, True), ("no checkpoints, no scene", 0.0, False)]
    runs = {name: [] for name, _, _ in cases}
    with tempfile.TemporaryDirectory(prefix="bench_checkpoint_") as folder:
        one_run(folder, 10.0, 0.0, True, -1)              # the FMUs built or found in the cache
        for r in range(args.repeats):
            for i, (name, every, scene) in enumerate(cases):
                runs[name].append(one_run(folder, args.stop_time, every, scene, i))
    print(f"paper-attitude-ar, {args.stop_time:g} s, {args.repeats} runs of each case "
          "(alternating), whole run incl. set-up and log [s]:")
    print(f"{'case':26s} {'CPU best':>8s} {'median':>7s} {'ratio':>6s}  {'wall best':>9s} "
          f"{'median':>7s} {'ratio':>6s}  {'digests':>7s} {'writing':>7s} {'n':>3s} {'kB':>5s}")
    base = {k: statistics.median(x[k] for x in runs[cases[0][0]]) for k in (0, 1)}
    for name, _, _ in cases:
        wall = [x[0] for x in runs[name]]
        cpu = [x[1] for x in runs[name]]
        digests = statistics.median(x[2][0] for x in runs[name])
        writing = statistics.median(x[2][1] for x in runs[name])
        sizes = runs[name][-1][3]
        kb = statistics.mean(sizes) / 1e3 if sizes else 0.0
        print(f"{name:26s} {min(cpu):8.2f} {statistics.median(cpu):7.2f} "
              f"{statistics.median(cpu) / base[1]:6.3f}  {min(wall):9.2f} "
              f"{statistics.median(wall):7.2f} {statistics.median(wall) / base[0]:6.3f}  "
              f"{digests:7.3f} {writing:7.3f} {len(sizes):3d} {kb:5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
