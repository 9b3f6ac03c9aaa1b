"""The FMI 3.0 path beside the FMI 2.0 path: what the FMI layer costs per FMU per step.

    python benchmarks/bench_fmi3.py [--scenario paper-attitude-ar] [--steps 300]

Two measurements, each taking FMI 2 and FMI 3 in turn in one process (the machine is shared and
noisy, so compare the ratios of one run):
  1. per FMU: reading every output and writing every input once, through the master's fast path
     (one fmi2GetReal / fmi3GetFloat64 call; FMI 2 moves one scalar per value reference, FMI 3
     one array), in us per call and per value moved;
  2. per scenario: the master's step (no log) through FMI 2 and FMI 3 FMUs against the slave
     classes called directly: (master - direct) / instances is the FMI layer and the master's
     wiring per FMU per step.
"""

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_master import direct_loop                     # noqa: E402
from timing import per_step_spread                       # noqa: E402

from cosim.runtime.fmi import open_instance              # noqa: E402
from cosim.runtime.fmucache import project_fmu           # noqa: E402
from cosim.runtime.master import Master                  # noqa: E402
from cosim.runtime.scenario import load                  # noqa: E402

MODELS = ["OrbitEnvironment", "AttitudeTruth", "CssAlbedo", "ArAlbedoEstimator", "AttitudeFilter"]


def io_costs(model, fmi_version, calls=2000):
    """(outputs read, us per read, inputs written, us per write) of one initialised instance."""
    with open_instance(project_fmu(model, fmi_version=fmi_version), f"{model}{fmi_version}") as f:
        f.initialize(0.0, 100.0)
        variables = f.model_description.modelVariables
        outputs = [v.name for v in variables if v.causality == "output" and v.type == "Real"]
        inputs = [v.name for v in variables if v.causality == "input" and v.type == "Real"]
        read, write = f.reader(outputs), f.writer(inputs)
        current = [float(v.start or 0.0) for v in variables
                   if v.causality == "input" and v.type == "Real"]
        read_us = per_step_spread(lambda k: read(), calls)[0]
        write_us = per_step_spread(lambda k: write(current), calls)[0] if inputs else 0.0
    return len(outputs), read_us, len(inputs), write_us


def master_step(scenario_name, steps, fmi_version):
    sc = load(scenario_name)
    sc.stop_time = steps * sc.step_size
    summary = Master(sc, None, say=lambda line: None, fmi_version=fmi_version).run()
    return summary.loop_seconds / steps


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-attitude-ar")
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    print("per FMU, best of 11 repeats of 2000 calls: outputs read / inputs written in one call")
    print(f"{'model':18s} {'values':>7s} {'FMI 2 us':>9s} {'FMI 3 us':>9s} {'3/2':>5s}   "
          f"{'values':>7s} {'FMI 2 us':>9s} {'FMI 3 us':>9s} {'3/2':>5s}")
    for model in MODELS:
        n_out, r2, n_in, w2 = io_costs(model, 2)
        _, r3, _, w3 = io_costs(model, 3)
        print(f"{model:18s} {n_out:7d} {r2:9.1f} {r3:9.1f} {r3 / r2:5.2f}   {n_in:7d} "
              f"{w2:9.1f} {w3:9.1f} {w3 / w2 if w2 else float('nan'):5.2f}")
    n_inst = len(load(args.scenario).instances)
    rows = {"direct": [], 2: [], 3: []}
    for _ in range(3):
        rows["direct"].append(direct_loop(load(args.scenario), args.steps))
        rows[2].append(master_step(args.scenario, args.steps, 2))
        rows[3].append(master_step(args.scenario, args.steps, 3))
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"\nscenario {args.scenario}: {n_inst} instances, {args.steps} steps, median of 3 runs, "
          "no log")
    for key, label in (("direct", "slave classes called directly"), (2, "master, FMI 2.0"),
                       (3, "master, FMI 3.0")):
        print(f"  {label:30s} {med[key] * 1e3:8.3f} ms/step")
    for v in (2, 3):
        print(f"  FMI {v}.0 layer and wiring per FMU per step: "
              f"{(med[v] - med['direct']) / n_inst * 1e6:6.0f} us")
    print(f"  FMI 3.0 / FMI 2.0 of that overhead: "
          f"{(med[3] - med['direct']) / (med[2] - med['direct']):.2f}")


if __name__ == "__main__":
    main()
