"""The whole run as the user waits for it, against Basilisk's albedo module alone.

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_user_run.py [--stop-time 6000]
        [--baseline ../main]

Times ``albedo-cosim run paper-attitude-ar --stop-time S`` as a subprocess from start to exit
(interpreter start, FMU instantiation, the CERES map read, every step, the MCAP log, the summary
read back), with the FMUs already in the cache (a first run after a change also builds them: that
time is printed apart), and Basilisk's albedo module alone for the same 24 photodiodes over the
same number of 1-s steps (measured over 300 steps and scaled), in the same run of this script.
Also the start-up (the same command with ``--stop-time 1``, best of 3) and the in-process step
(the run's own ms/step line), and the part of the whole run outside the run's own time (the
interpreter, imports and scenario before it, the summary after it). ``--baseline DIR``: the same for another checkout with its own
``.venv`` (e.g. main), its runs alternating with these. The children run without
PYTHONDONTWRITEBYTECODE (a user's default: Python keeps its bytecode). ``--scenario FILE``: another
scenario file instead of the built-in ``paper-attitude-ar``; ``--also FILE`` (repeatable): this
checkout with that scenario file too, in the same alternation (e.g. a copy with ``[log]
scene_every = 10`` or ``scene = false``: what the review scene costs, in the same run). Target: >= 20x.
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_master import basilisk_step       # noqa: E402


SCENARIO = "paper-attitude-ar"


def user_run(python, stop_time, out, cwd=None, scenario=None):
    """(seconds from start to exit, the run's own ms per step, the run's own seconds) of one
    run."""
    command = [str(python), "-m", "cosim.cli", "run", scenario or SCENARIO, "--out", str(out),
               "--force", "--stop-time", str(stop_time)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=cwd, env=env)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"the run failed: {done.stderr}")
    own = re.search(r"\(([0-9.]+) s, ([0-9.]+) ms/step", done.stderr)
    if own is None:
        return seconds, float("nan"), float("nan")
    return seconds, float(own.group(2)), float(own.group(1))


def measure(checkouts, stop_time, repeats):
    """{label: {"first", "runs", "steps", "startups"}}, the checkouts' runs alternating."""
    rows = {label: {"runs": [], "steps": [], "startups": [], "outside": []} for label in checkouts}
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run.mcap"
        for label, (python, cwd, *scenario) in checkouts.items():
            rows[label]["first"] = user_run(python, 10.0, out, cwd, *scenario)[0]   # the cache
        for _ in range(repeats):
            for label, (python, cwd, *scenario) in checkouts.items():
                seconds, step, own = user_run(python, stop_time, out, cwd, *scenario)
                rows[label]["runs"].append(seconds)
                rows[label]["steps"].append(step)
                rows[label]["outside"].append(seconds - own)
        for _ in range(3):
            for label, (python, cwd, *scenario) in checkouts.items():
                rows[label]["startups"].append(user_run(python, 1.0, out, cwd, *scenario)[0])
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=6000.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--baseline", type=Path, help="another checkout with its .venv")
    parser.add_argument("--scenario", type=Path, help="a scenario file instead of the built-in "
                        "paper-attitude-ar")
    parser.add_argument("--also", type=Path, action="append", default=[],
                        help="this checkout with this scenario file too (repeatable)")
    args = parser.parse_args()
    global SCENARIO
    if args.scenario:
        SCENARIO = str(args.scenario.resolve())
    if not os.environ.get("ALBEDO_COSIM_DATA"):
        raise SystemExit("set ALBEDO_COSIM_DATA to the folder of the CERES maps")
    checkouts = {"this checkout": (sys.executable, None)}
    for extra in args.also:
        checkouts[f"this checkout, {extra.name}"] = (sys.executable, None, str(extra.resolve()))
    if args.baseline:
        checkouts[f"baseline {args.baseline}"] = (args.baseline.resolve() / ".venv" / "bin" / "python",
                                                  args.baseline.resolve())
    rows = measure(checkouts, args.stop_time, args.repeats)
    basilisk = basilisk_step()
    steps = int(args.stop_time)
    for label, row in rows.items():
        best = min(row["runs"])
        print(f"{label}:")
        print(f"  first short run (FMU cache filled if it was empty): {row['first']:.1f} s")
        name = Path(checkouts[label][2] if len(checkouts[label]) > 2 else SCENARIO).name
        print(f"  albedo-cosim run {name} --stop-time {args.stop_time:g}: {best:.2f} s "
              f"(runs: {', '.join(f'{s:.2f}' for s in row['runs'])})")
        print(f"  in-process step (the run's own line): {min(row['steps']):.3f} ms "
              f"(runs: {', '.join(f'{s:.3f}' for s in row['steps'])})")
        print(f"  start-up, --stop-time 1 from start to exit: {min(row['startups']):.2f} s "
              f"(runs: {', '.join(f'{s:.2f}' for s in row['startups'])})")
        print(f"  outside the run's own time (interpreter, imports, scenario, the summary after "
              f"it; the run's line '(X s, ...)' is set-up and steps): {min(row['outside']):.2f} s "
              f"(runs: {', '.join(f'{s:.2f}' for s in row['outside'])})")
        if basilisk is not None:
            print(f"  ratio: {basilisk * steps / best:.1f}x Basilisk (target >= 20x)")
    if basilisk is None:
        print("Basilisk or the CERES data not at hand: no comparison")
        return
    print(f"Basilisk's albedo module alone, 24 photodiodes, {steps} steps: {basilisk * steps:.1f} s "
          f"({basilisk * 1e3:.2f} ms/step)")


if __name__ == "__main__":
    main()
