"""The master's own cost: FMI calls, connections and MCAP, against the slave classes called directly.

    python benchmarks/bench_master.py [--scenario demo] [--steps 300]

Runs the scenario three ways in one process and prints ms per step:
  direct   the slave classes (the same Python objects the FMUs hold) called in a plain loop,
           wired the same way, no FMI and no log;
  master   albedo-cosim's master through FMPy and the FMUs, without a log;
  logged   the same with the MCAP log.
The FMI+master overhead is master / direct (target < 1.5); the master's own cost per FMU per
step is (logged - direct) / instances.
"""

import argparse
import importlib.util
import os
import statistics
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import read_model_description

from cosim.runtime.master import Master, resolve_fmu
from cosim.runtime.scenario import load


class DirectInstance:
    """The FmuInstance interface on a slave object created in this interpreter (no FMI)."""

    def __init__(self, path, name, logging_on=True):
        self.name = name
        self.model_description = md = read_model_description(str(path))
        self.variables = {v.name: v for v in md.modelVariables}
        self.log = []
        self._dir = tempfile.mkdtemp(prefix=f"direct_{name}_")
        with zipfile.ZipFile(path) as z:
            z.extractall(self._dir)
        resources = Path(self._dir) / "resources"
        module_name = (resources / "slavemodule.txt").read_text().strip()
        sys.path.insert(0, str(resources))
        spec = importlib.util.spec_from_file_location(f"direct_{name}", resources / f"{module_name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        cls = getattr(module, md.coSimulation.modelIdentifier)
        self.slave = cls(instance_name=name, resources=str(resources))

    def refs(self, names):
        return [self.variables[n].valueReference for n in names]

    def set(self, values):
        for name, value in values.items():
            var = self.variables[name]
            setter = {"Real": self.slave.set_real, "Integer": self.slave.set_integer,
                      "Boolean": self.slave.set_boolean, "String": self.slave.set_string}[var.type]
            setter([var.valueReference], [value])

    def reader(self, names):
        refs = self.refs(names)
        return lambda: self.slave.get_real(refs)

    def writer(self, names):
        refs = self.refs(names)
        return lambda values: self.slave.set_real(refs, list(values))

    def initialize(self, start_time=0.0, stop_time=None, enter_only=False):
        self.slave.setup_experiment(start_time, stop_time, None)
        self.slave.enter_initialization_mode()
        if not enter_only:
            self.exit_initialization()

    def exit_initialization(self):
        self.slave.exit_initialization_mode()

    def step(self, time_s, step_size):
        if not self.slave.do_step(time_s, step_size):
            raise RuntimeError(f"{self.name}: do_step failed")

    def close(self):
        pass


def direct_loop(scenario, steps):
    """The plain loop: every instance set, stepped and read in execution order."""
    master = Master(scenario, None, say=lambda line: None, instance_factory=DirectInstance)
    paths = {n: resolve_fmu(scenario, s.fmu) for n, s in scenario.instances.items()}
    for n, p in paths.items():
        master.instances[n] = DirectInstance(p, n)
    params = {n: master._parameters(n, f) for n, f in master.instances.items()}
    connections = master._connections()
    order, _ = master._order(connections)
    outs = {n: [v.name for v in master.instances[n].model_description.modelVariables
                if v.causality == "output"] for n in order}
    read = {n: master.instances[n].reader(outs[n]) for n in order}
    idx = {n: {v: i for i, v in enumerate(outs[n])} for n in order}
    feeds = {n: [] for n in order}
    for src, sv, dst, dv, _ in connections:
        feeds[dst].append((src, [idx[src][v] for v in sv], master.instances[dst].writer(dv)))
    for n in order:
        master.instances[n].set(params[n])
        master.instances[n].initialize(0.0, scenario.stop_time)
    values = {n: read[n]() for n in order}
    h = scenario.step_size
    t0 = time.perf_counter()
    for k in range(steps):
        for n in order:
            for src, picks, write in feeds[n]:
                buf = values[src]
                write([buf[i] for i in picks])
            master.instances[n].step(k * h, h)
            values[n] = read[n]()
    return (time.perf_counter() - t0) / steps


def master_run(scenario, steps, log):
    scenario.stop_time = steps * scenario.step_size
    out = None
    if log:
        out = os.path.join(tempfile.mkdtemp(prefix="bench_master_"), "run.mcap")
    summary = Master(scenario, out, say=lambda line: None).run()
    return summary.loop_seconds / steps


def basilisk_step():
    """Seconds per step of Basilisk's albedo module for the default constellation at 730 km on
    the CERES 1x1 map, or None without Basilisk or the data."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import basilisk_reference
    from fmus.css_albedo.constellation import Constellation
    data = Path(os.environ.get("ALBEDO_COSIM_DATA", Path(__file__).resolve().parents[2] / "shared" / "data" / "albedo"))
    if not basilisk_reference.available() or not (data / "Earth_ALB_2018_CERES_Clear_1x1.csv").is_file():
        return None
    c = Constellation.default()
    ref = basilisk_reference.BasiliskAlbedo(c.normals_B, c.fov, data, "Earth_ALB_2018_CERES_Clear_1x1.csv")
    return ref.seconds_per_call([7.101e6, 0.0, 0.0], [1.2e11, 8e10, 3e10], calls=10)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="demo")
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    scenario = load(args.scenario)
    n_inst = len(scenario.instances)
    rows = {"direct": [], "master": [], "logged": []}
    for _ in range(3):
        rows["direct"].append(direct_loop(load(args.scenario), args.steps))
        rows["master"].append(master_run(load(args.scenario), args.steps, False))
        rows["logged"].append(master_run(load(args.scenario), args.steps, True))
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"scenario {args.scenario}: {n_inst} instances, {args.steps} steps, median of 3 runs")
    for k in ("direct", "master", "logged"):
        print(f"  {k:7s} {med[k] * 1e3:8.3f} ms/step")
    print(f"FMI+master overhead: master / direct = {med['master'] / med['direct']:.2f} (target < 1.5)")
    basilisk = basilisk_step()
    if basilisk is not None:
        print(f"Basilisk's albedo module alone, the same 24 photodiodes, CERES 1x1: "
              f"{basilisk * 1e3:.2f} ms/step; the whole logged step is "
              f"{basilisk / med['logged']:.1f}x faster (target >= 10x)")
    print(f"master's own cost (FMI, connections, MCAP) per FMU per step: "
          f"{(med['logged'] - med['direct']) / n_inst * 1e6:.0f} us "
          f"(of which MCAP {(med['logged'] - med['master']) / n_inst * 1e6:.0f} us)")


if __name__ == "__main__":
    main()
