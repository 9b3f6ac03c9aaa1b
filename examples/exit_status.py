"""Exit statuses of processes that host the FMUs, over repeated runs.

    python examples/exit_status.py [--runs 50] [--checker-runs 10] [--fmus DIR]

builds the five FMUs (or takes them from DIR), then
- runs a plain FMPy script that simulates OrbitEnvironment and CssAlbedo (no ``os._exit``, no
  special exit handling) ``--runs`` times and counts the non-zero exit statuses: the FMUs that
  pythonfmu builds alone made such a script abort at exit, in their unload hook, a few times in
  ten (PythonFMU issues #228, #229);
- runs the FMI Compliance Checker on every FMU in an empty environment ``--checker-runs`` times
  and counts the runs that fail or report a warning or error of the checker.
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SCRIPT = """
import sys
from fmpy import simulate_fmu
folder = sys.argv[1]
simulate_fmu(folder + "/OrbitEnvironment.fmu", stop_time=20, step_size=1, output_interval=1)
simulate_fmu(folder + "/CssAlbedo.fmu", stop_time=20, step_size=1, output_interval=1)
"""

CHECKER = (Path(__file__).resolve().parents[1].parent / "shared" / "tools" /
           "fmi-compliance-checker" / "fmuCheck.linux64")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50, help="runs of the plain FMPy script")
    parser.add_argument("--checker-runs", type=int, default=10,
                        help="runs of the Compliance Checker over the five FMUs")
    parser.add_argument("--fmus", help="folder with the five FMUs (default: build them)")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="albedo_cosim_exit_"))
    if args.fmus:
        fmus = Path(args.fmus)
    else:
        from cosim.runtime.build import build_all
        fmus = work / "fmus"
        build_all(fmus)
    script = work / "plain.py"
    script.write_text(SCRIPT)
    statuses = [subprocess.run([sys.executable, str(script), str(fmus)], capture_output=True,
                               cwd=work).returncode for _ in range(args.runs)]
    bad = [s for s in statuses if s != 0]
    print(f"plain FMPy script, {args.runs} runs: {len(bad)} non-zero exits {sorted(set(bad))}")
    if not CHECKER.is_file():
        print(f"no Compliance Checker at {CHECKER}")
        return
    failures = 0
    for _ in range(args.checker_runs):
        for fmu in sorted(fmus.glob("*.fmu")):
            log = work / "check.log"
            done = subprocess.run([str(CHECKER), "-k", "cs", "-s", "60", "-h", "1", "-n", "0",
                                   "-t", str(work), "-o", str(work / "out.csv"), "-e", str(log),
                                   str(fmu)], env={"PATH": "/usr/bin:/bin"}, cwd=work,
                                  capture_output=True)
            text = log.read_text() if log.exists() else ""
            if done.returncode != 0 or "0 Warning(s)\n\t0 Error(s)" not in text:
                failures += 1
    print(f"Compliance Checker, {args.checker_runs} runs x {len(list(fmus.glob('*.fmu')))} FMUs "
          f"in an empty environment: {failures} failures")


if __name__ == "__main__":
    os.environ.pop("PYTHONPATH", None)
    main()
