"""Resume against the uninterrupted run, bit for bit, at the issue's size (too long for the tests).

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/check_resume.py [--stop-time 2000] [--every 100] [--at 1000] [--kill-after 4]

Through the command line, as a user runs it, in a scratch folder:

1. ``run paper-attitude-ar --stop-time S`` (the uninterrupted run, no checkpoints);
2. the same with ``--checkpoint-every E``; then ``resume LOG --at T --out NEW``;
3. the same with ``--checkpoint-every E`` killed with SIGKILL ``--kill-after`` s after its
   log appeared (the set-up done: the FMUs loaded and checked); then
   ``resume LOG.partial.mcap --out NEW`` (no ``--at``: its last checkpoint).

Prints, for each resumed log, from which checkpoint it continued and how many messages of each
topic are byte for byte those of the uninterrupted run (every /filter message must be); exit 1
if any differs.
"""

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim.runtime.mcapread import read_log, run_topics


def cli(*args):
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"albedo-cosim {' '.join(map(str, args))}: exit {proc.returncode}\n"
                 f"{proc.stderr[-2000:]}")
    return proc, time.perf_counter() - started


def compare(name, reference, new, note):
    """Print how many messages of each topic are equal; True when all are."""
    a, b = run_topics(reference), run_topics(new)
    ok = a.keys() == b.keys()
    print(f"{name}: {note}")
    for topic in sorted(a):
        got = b.get(topic, [])
        same = sum(x == y for x, y in zip(a[topic], got))
        equal = same == len(a[topic]) == len(got)
        ok &= equal
        print(f"  {topic:24s} {same:6d} of {len(a[topic]):6d} messages equal bit for bit"
              f" ({len(got)} in the resumed log){'' if equal else '  DIFFERENT'}")
    return ok


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=2000.0)
    parser.add_argument("--every", type=float, default=100.0)
    parser.add_argument("--at", type=float, default=1000.0)
    parser.add_argument("--kill-after", type=float, default=4.0)
    args = parser.parse_args()
    run = ("run", "paper-attitude-ar", "--stop-time", args.stop_time)
    ok = True
    with tempfile.TemporaryDirectory(prefix="check_resume_") as tmp:
        folder = Path(tmp)
        plain, cp = folder / "plain.mcap", folder / "cp.mcap"
        _, seconds = cli(*run, "--out", plain)
        print(f"uninterrupted run: {seconds:.1f} s")
        cli(*run, "--checkpoint-every", args.every, "--out", cp)
        proc, seconds = cli("resume", cp, "--at", args.at, "--out", folder / "at.mcap")
        line = next(x for x in proc.stderr.splitlines() if x.startswith("resuming"))
        ok &= compare(f"resume --at {args.at:g}", plain, folder / "at.mcap",
                      f"{line} ({seconds:.1f} s)")

        killed = folder / "killed.mcap"
        partial = folder / "killed.partial.mcap"
        proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", *map(str, run),
                                 "--checkpoint-every", str(args.every), "--out", str(killed)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.time()
        while not partial.exists() and proc.poll() is None and time.time() - t0 < 300:
            time.sleep(0.01)                # the set-up done: the log is opened
        time.sleep(args.kill_after)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        if killed.exists() or not partial.exists():
            sys.exit(f"the run was not cut short after {args.kill_after:g} s "
                     f"(complete: {killed.exists()}); give a smaller --kill-after")
        log = read_log(partial)
        steps = len(log.topics["/filter"].messages) if "/filter" in log.topics else 0
        print(f"killed (SIGKILL) {args.kill_after:g} s after its log appeared: "
              f"{partial.stat().st_size} bytes, {steps} /filter messages, {len(log.attachments)} checkpoints, "
              f"complete={log.complete}")
        proc, seconds = cli("resume", partial, "--out", folder / "after_kill.mcap")
        line = next(x for x in proc.stderr.splitlines() if x.startswith("resuming"))
        ok &= compare("resume (no --at) of the killed run", plain, folder / "after_kill.mcap",
                      f"{line} ({seconds:.1f} s)")
    print("all equal" if ok else "DIFFERENCES")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
