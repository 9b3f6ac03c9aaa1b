"""The system FMU's step against the master's step for the same scenario, in one process.

    python benchmarks/bench_system_fmu.py [--scenario paper-attitude-ar] [--steps 400] [--repeat 3]

Exports the scenario with ``export-fmu`` (in a fresh process, as a user would), then times, for
the same steps and in turns (so that the machine's load falls on all of them alike):
- the master's step without a log (``Master.advance``, the body of its stepping loop);
- the system FMU in FMPy's ``FMU2Slave``: ``fmi2DoStep`` and then ``fmi2GetReal`` of the three
  ``filter.sigma_BN_est`` outputs (what a system model connects), and of every output.
Each is timed in CPU seconds of this process (``time.process_time``: other processes on the
shared machine do not count) and in wall seconds. Prints the medians of ``--repeat`` runs and the
ratios to the master's step.
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.runtime.fmi import safe_extract
from cosim.runtime.master import Master
from cosim.runtime.scenario import load


def timed(step, steps):
    """(CPU seconds, wall seconds) per call of ``step(k)`` for k = 0 .. steps - 1."""
    cpu, wall = time.process_time(), time.perf_counter()
    for k in range(steps):
        step(k)
    return (time.process_time() - cpu) / steps, (time.perf_counter() - wall) / steps


def master_step(scenario, steps):
    master = Master(load(scenario, stop_time=steps), None, say=lambda line: None)
    wiring = master.start()
    try:
        return timed(lambda k: master.advance(wiring, k), steps)
    finally:
        master.close()


def system_step(fmu, steps, names):
    md = read_model_description(str(fmu))
    refs = [v.valueReference for v in md.modelVariables if v.name in names] if names else \
        [v.valueReference for v in md.modelVariables if v.causality == "output"]
    folder = tempfile.mkdtemp(prefix="bench_system_")
    safe_extract(fmu, folder)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="system")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0, stopTime=float(steps))
    slave.enterInitializationMode()
    slave.exitInitializationMode()

    def step(k):
        slave.doStep(currentCommunicationPoint=float(k), communicationStepSize=1.0)
        slave.getReal(refs)
    try:
        return timed(step, steps), len(refs)
    finally:
        slave.terminate()
        slave.freeInstance()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-attitude-ar")
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_system_fmu_"))
    fmu = work / "system.fmu"
    subprocess.run([sys.executable, "-m", "cosim.cli", "export-fmu", args.scenario, "--out",
                    str(fmu), "--stop-time", str(args.steps)], check=True, capture_output=True)
    sigma = [f"filter.sigma_BN_est[{i}]" for i in (1, 2, 3)]
    times = {"master step (no log)": [], "system FMU, 3 outputs read": [],
             "system FMU, every output read": []}
    n_outputs = 0
    for _ in range(args.repeat):
        times["master step (no log)"].append(master_step(args.scenario, args.steps))
        times["system FMU, 3 outputs read"].append(system_step(fmu, args.steps, sigma)[0])
        seconds, n_outputs = system_step(fmu, args.steps, None)
        times["system FMU, every output read"].append(seconds)
    base = [statistics.median(t[i] for t in times["master step (no log)"]) for i in (0, 1)]
    print(f"{args.scenario}, {args.steps} steps, median of {args.repeat} (every output: "
          f"{n_outputs} values); CPU / wall ms per step, ratio to the master's step")
    for name, values in times.items():
        cpu, wall = (statistics.median(t[i] for t in values) for i in (0, 1))
        print(f"  {name:<32} {cpu * 1e3:7.3f} / {wall * 1e3:7.3f} ms   "
              f"{cpu / base[0]:5.2f} x / {wall / base[1]:5.2f} x")


if __name__ == "__main__":
    main()
