"""The whole run as the user waits for it, against Basilisk's albedo module alone.

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_user_run.py [--stop-time 6000]

Times ``albedo-cosim run paper-attitude-ar --stop-time S`` as a subprocess from start to exit
(interpreter start, FMU instantiation, the CERES map read, every step, the MCAP log), with the FMUs
already in the cache (a first run after a change also builds them: that time is printed apart),
and Basilisk's albedo module alone for the same 24 photodiodes over the same number of 1-s steps
(measured over 300 steps and scaled), in the same run of this script. Target: >= 10x.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_master import basilisk_step       # noqa: E402


def user_run(stop_time, out):
    command = [sys.executable, "-m", "cosim.cli", "run", "paper-attitude-ar", "--out", str(out),
               "--force", "--stop-time", str(stop_time)]
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"the run failed: {done.stderr}")
    return seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=6000.0)
    args = parser.parse_args()
    if not os.environ.get("ALBEDO_COSIM_DATA"):
        raise SystemExit("set ALBEDO_COSIM_DATA to the folder of the CERES maps")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run.mcap"
        first = user_run(10.0, out)             # builds the FMUs into the cache if needed
        ours = [user_run(args.stop_time, out) for _ in range(2)]
    basilisk = basilisk_step()
    steps = int(args.stop_time)
    print(f"first short run (FMU cache filled if it was empty): {first:.1f} s")
    print(f"albedo-cosim run paper-attitude-ar --stop-time {args.stop_time:g}: "
          f"{min(ours):.1f} s (runs: {', '.join(f'{s:.1f}' for s in ours)})")
    if basilisk is None:
        print("Basilisk or the CERES data not at hand: no comparison")
        return
    print(f"Basilisk's albedo module alone, 24 photodiodes, {steps} steps: {basilisk * steps:.1f} s "
          f"({basilisk * 1e3:.2f} ms/step)")
    print(f"ratio: {basilisk * steps / min(ours):.1f}x (target >= 10x)")


if __name__ == "__main__":
    main()
