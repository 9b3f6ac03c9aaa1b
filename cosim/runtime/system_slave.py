"""The system FMU's slave: a whole scenario, its FMUs and connections, as one FMI 2.0 FMU.

``albedo-cosim export-fmu`` (:mod:`cosim.runtime.system_fmu`) bundles into the FMU's resources the
scenario resolved at export (``system.toml``: every parameter as the master applies it, the
seeds, the epoch, the connections, the bundled FMUs by relative path), the FMUs themselves and a
private copy of this project's master. This slave runs them with that master: the same execution
order, the same one-step delay where a loop is broken, the same parameters, so the numbers equal
``albedo-cosim run``'s with the same settings.

Variables: every Real output of every instance as ``<instance>.<variable>``
(``filter.sigma_BN_est[1]``); every Real input that the scenario leaves unconnected as an input
``<instance>.<variable>`` (its start value is the inner FMU's), passed on before each step.
Time 0 is the scenario's epoch; a communication step must be a whole number of the scenario's
steps (``step_size``), each made by the master in turn.
"""

import math
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from cosim.runtime.master import Master
from cosim.runtime.scenario import load

#: the resolved scenario in the resources
SYSTEM_FILE = "system.toml"


def _real_variables(fmu_path):
    """[(name, causality, description, start)] of the Real variables of an FMU (its XML)."""
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    out = []
    for var in root.find("ModelVariables"):
        real = var.find("Real")
        if real is not None and var.get("causality") in ("output", "input"):
            out.append((var.get("name"), var.get("causality"), var.get("description") or "",
                        float(real.get("start", "0"))))
    return out


class AlbedoCosimSystem(Fmi2Slave):
    """A scenario of albedo-cosim FMUs as one co-simulation FMU."""

    author = "albedo-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.scenario = load(Path(self.resources) / SYSTEM_FILE)
        sc = self.scenario
        self.modelName = "".join(c if c.isalnum() else "_" for c in sc.name)
        self.description = (f"The albedo-cosim scenario {sc.name!r} as one FMU: "
                            f"{', '.join(sc.instances)} ({sc.description})".rstrip(" ()"))
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=sc.stop_time,
                                                    step_size=sc.step_size)
        connected = {(c.target, c.target_var) for c in sc.connections}
        self.outputs = {}                 # instance -> its output values (the master's list)
        self.external = {}                # instance -> {input name: value} set by the host
        self._starts = {}                 # (instance, input) -> the inner FMU's start value
        self._changed = set()             # instances whose inputs the host set since the last step
        self._output_refs = []            # value reference -> (instance, index) or None
        for name, spec in sc.instances.items():
            variables = _real_variables(Path(self.resources) / spec.fmu)
            outputs = [v for v in variables if v[1] == "output"]
            self.outputs[name] = [0.0] * len(outputs)
            for index, (var, _, text, _) in enumerate(outputs):
                self._register(f"{name}.{var}", Fmi2Causality.output, text,
                               getter=(lambda name=name, index=index: self.outputs[name][index]),
                               source=(name, index))
            for var, causality, text, start in variables:
                base = var.split("[")[0]
                if causality != "input" or (name, var) in connected or (name, base) in connected:
                    continue
                store = self.external.setdefault(name, {})
                store[var] = start
                self._starts[name, var] = start
                self._register(f"{name}.{var}", Fmi2Causality.input, text,
                               getter=(lambda store=store, var=var: store[var]),
                               setter=(lambda v, name=name, var=var: self._set_input(name, var,
                                                                                     v)))
        self.master = self.wiring = None
        self.writers = {}
        self.start_time = 0.0
        self.k = 0                        # communication steps made

    def _set_input(self, name, var, value):
        self.external[name][var] = float(value)
        self._changed.add(name)

    def _register(self, full, causality, text, getter, setter=None, source=None):
        self.register_variable(Real(full, causality=causality,
                                    variability=Fmi2Variability.continuous, description=text,
                                    getter=getter, setter=setter), nested=False)
        self._output_refs.append(source)

    # --- life cycle ------------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time or 0.0)
        if stop_time is not None and stop_time > self.start_time:
            h = self.scenario.step_size
            self.scenario.stop_time = math.ceil((stop_time - self.start_time) / h - 1e-9) * h

    def _say(self, line):
        self.log(line, Fmi2Status.ok, category="logAll")

    def exit_initialization_mode(self):
        # inputs the host set before initialisation go in as the master sets a scenario's values
        for name, store in self.external.items():
            for var, value in store.items():
                if value != self._starts[name, var]:
                    self.scenario.instances[name].parameters[var] = value
        self._changed.clear()
        master = Master(self.scenario, None, say=self._say)
        try:
            self.wiring = master.start()
        except Exception as exc:
            self.log(f"system {self.scenario.name!r}: set-up failed: {exc}", Fmi2Status.error)
            raise RuntimeError(str(exc)) from None
        self.master = master
        self.writers = {name: master.instances[name].writer(list(values))
                        for name, values in self.external.items()}
        self._publish()

    def _publish(self):
        values = self.wiring["values"]
        for name in self.outputs:
            self.outputs[name] = values[name]

    def do_step(self, current_time, step_size):
        if self.master is None:
            self.log("do_step before initialisation ended", Fmi2Status.error)
            return False
        h = self.scenario.step_size
        n = round(step_size / h)
        expected = self.start_time + self.k * h
        if n < 1 or abs(n * h - step_size) > 1e-9 * max(1.0, step_size) or \
                abs(current_time - expected) > 1e-9 * max(1.0, abs(expected)):
            self.log(f"system {self.scenario.name!r}: a step from t = {current_time} s of "
                     f"{step_size} s is not a whole number of its {h} s steps from t = "
                     f"{expected} s", Fmi2Status.error)
            return False
        try:
            for name in self._changed:
                self.writers[name](list(self.external[name].values()))
            self._changed.clear()
            for _ in range(n):
                self.master.advance(self.wiring, self.k)
                self.k += 1
        except Exception as exc:
            self.log(f"system {self.scenario.name!r}: {exc}", Fmi2Status.error)
            return False
        finally:
            self._publish()
        return True

    def terminate(self):
        if self.master is not None:
            self.master.close()
            self.master = None

    def __del__(self):
        try:
            self.terminate()
        except Exception:
            pass

    # --- the host reads many outputs each step: one list lookup each -----------------------------
    def get_real(self, vrs):
        refs, outputs, variables = self._output_refs, self.outputs, self.vars
        values = []
        for vr in vrs:
            source = refs[vr]
            values.append(outputs[source[0]][source[1]] if source else variables[vr].getter())
        return values
