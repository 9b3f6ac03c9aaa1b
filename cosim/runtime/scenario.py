"""Scenario files: what runs, how long, with which parameters, wired how, from which seed.

A scenario is TOML::

    name = "demo"
    description = "..."
    epoch_utc = "2018-06-01T00:00:00Z"    # given to every instance with an epoch_utc parameter
    step_size = 1.0                        # s
    stop_time = 600.0                      # s
    seed = 1                               # master seed; see instance_seed()
    allow_embedded_map = true              # a missing albedo map file falls back to the embedded one
    connections = ["orbit.B_N -> truth.B_N", ...]   # vectors expand to their components
                                           # (top-level keys come before the first [table])

    [build]                                # how the project's FMUs are built (optional)
    constellation = "paper-6x4"            # bundled name or a file, relative to this file
    albedo_map = ""                        # a map to bundle into CssAlbedo

    [instances.orbit]
    fmu = "OrbitEnvironment"               # a project FMU, or a path to any FMI 2.0 CS .fmu
    [instances.orbit.parameters]
    alt_km = 730.0                         # vectors as lists, matrices as lists of lists

    [shared]                               # one value for several instances' parameters
    css_noise_std = { value = 0.02, to = ["css.noise_std", "filter.css_noise_std"] }
                                           # --set shared.css_noise_std=0.05 changes it for all;
                                           # a target set on its own is kept, and the master
                                           # notes the mismatch in the log's metadata

    [log]
    tf = { B = "truth.q_BN", B_est = "filter.sigma_BN_est" }   # quaternion (4) or MRP (3) outputs

    [[faults]]                             # sensor faults the master injects (cosim.runtime.faults)
    signal = "truth.omega_meas_B"          # INSTANCE.OUTPUT
    start = 30.0                           # s; applies for start <= t < stop
    stop = 32.0
    kind = "nan"                           # nan | stuck | offset (with value = X)

Built-in scenarios live in ``cosim/scenarios/`` and are named without the ``.toml``.
"""

import difflib
import math
import tomllib
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .faults import parse_faults

BUILTIN_DIR = Path(__file__).resolve().parents[1] / "scenarios"


class ScenarioError(ValueError):
    """A scenario file or an override is wrong; the message says what and what to do."""


def builtin_scenarios():
    """{name: path} of the scenarios shipped with the package."""
    return {p.stem: p for p in sorted(BUILTIN_DIR.glob("*.toml"))}


def suggest(name, choices):
    """' (did you mean ...?)' for the closest of ``choices``, or ''."""
    close = difflib.get_close_matches(str(name), list(choices), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


@dataclass
class Instance:
    name: str
    fmu: str
    parameters: dict = field(default_factory=dict)


@dataclass
class Connection:
    source: str          # instance
    source_var: str      # variable name (scalar) or vector base name
    target: str
    target_var: str
    text: str

    def __str__(self):
        return self.text


@dataclass
class Scenario:
    name: str
    text: str
    path: Path
    epoch_utc: str
    step_size: float
    stop_time: float
    seed: int
    instances: dict
    connections: list
    description: str = ""
    allow_embedded_map: bool = False
    build: dict = field(default_factory=dict)
    tf: dict = field(default_factory=dict)
    shared: dict = field(default_factory=dict)      # name -> {"value": v, "to": [(inst, param)]}
    overridden: set = field(default_factory=set)    # (instance, param) set by --set
    faults: list = field(default_factory=list)      # [Fault] of the [[faults]] tables

    def shared_for(self, instance):
        """{param: value} the [shared] table gives ``instance``."""
        return {param: spec["value"] for spec in self.shared.values()
                for inst, param in spec["to"] if inst == instance}

    @property
    def steps(self):
        """Number of communication steps: stop_time / step_size (an integer, checked at load)."""
        return int(round(self.stop_time / self.step_size))

    def instance_seed(self, instance):
        """Seed of ``instance``, derived from the master seed and the instance's name (stable)."""
        sequence = np.random.SeedSequence([int(self.seed), zlib.crc32(instance.encode())])
        return int(sequence.generate_state(1, np.uint32)[0] & 0x7FFFFFFF)


def _number(data, key, default, path):
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{path}: {key} must be a number, got {value!r}")
    return float(value)


def parse_connection(text, path):
    parts = [p.strip() for p in str(text).split("->")]
    if len(parts) != 2 or not all(parts):
        raise ScenarioError(f"{path}: connection {text!r} must read 'instance.variable -> "
                            "instance.variable'")
    ends = []
    for part in parts:
        if "." not in part:
            raise ScenarioError(f"{path}: connection end {part!r} in {text!r} must be "
                                "'instance.variable'")
        inst, var = part.split(".", 1)
        ends.append((inst, var))
    return Connection(ends[0][0], ends[0][1], ends[1][0], ends[1][1], f"{parts[0]} -> {parts[1]}")


def load(scenario, seed=None, stop_time=None):
    """Load a scenario from a path or a built-in name; ``seed``/``stop_time`` override the file's."""
    builtin = builtin_scenarios()
    path = Path(scenario)
    if str(scenario) in builtin:
        path = builtin[str(scenario)]
    elif not path.is_file():
        raise ScenarioError(f"unknown scenario {scenario!r}: neither a file nor a built-in "
                            f"scenario{suggest(scenario, builtin)}; built-in: "
                            f"{', '.join(builtin)}")
    text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    known = {"name", "description", "epoch_utc", "step_size", "stop_time", "seed",
             "allow_embedded_map", "build", "instances", "connections", "log", "shared",
             "faults"}
    unknown = set(data) - known
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {sorted(unknown)}; known: {sorted(known)}")
    step = _number(data, "step_size", 1.0, path)
    stop = _number(data, "stop_time", 600.0, path) if stop_time is None else float(stop_time)
    if not step > 0:
        raise ScenarioError(f"{path}: step_size must be > 0, got {step}")
    if not (stop > 0 and math.isfinite(stop)):
        raise ScenarioError(f"stop time must be a finite number > 0 s, got {stop}")
    if abs(stop / step - round(stop / step)) > 1e-9 * max(1.0, stop / step):
        raise ScenarioError(f"stop time {stop} s is not a whole number of steps of {step} s")
    master_seed = data.get("seed", 0) if seed is None else seed
    if isinstance(master_seed, bool) or not isinstance(master_seed, int) or master_seed < 0:
        raise ScenarioError(f"seed must be an integer >= 0, got {master_seed!r}")
    instances = _instances(data, path)
    connections = [parse_connection(c, path) for c in data.get("connections", [])]
    for c in connections:
        for inst in (c.source, c.target):
            if inst not in instances:
                raise ScenarioError(f"{path}: connection {c} names instance {inst!r}, which the "
                                    f"scenario does not have{suggest(inst, instances)}")
    shared = _shared(data.get("shared", {}), instances, path)
    log = data.get("log", {})
    tf = dict(log.get("tf", {}))
    for frame, signal in tf.items():
        if "." not in signal or signal.split(".", 1)[0] not in instances:
            inst = signal.split(".", 1)[0]
            raise ScenarioError(f"{path}: log.tf.{frame} = {signal!r} names no instance of the "
                                f"scenario{suggest(inst, instances)}")
    return Scenario(name=data.get("name", path.stem), text=text, path=path,
                    epoch_utc=data.get("epoch_utc", "2018-06-01T00:00:00Z"), step_size=step,
                    stop_time=stop, seed=master_seed, instances=instances,
                    connections=connections, description=data.get("description", ""),
                    allow_embedded_map=bool(data.get("allow_embedded_map", False)),
                    build=dict(data.get("build", {})), tf=tf, shared=shared,
                    faults=parse_faults(data.get("faults", []), path))


def _instances(data, path):
    """{name: Instance} of the [instances.*] tables, checked."""
    instances = {}
    for name, spec in (data.get("instances") or {}).items():
        if not isinstance(spec, dict) or "fmu" not in spec:
            raise ScenarioError(f"{path}: [instances.{name}] needs fmu = \"...\"")
        extra = set(spec) - {"fmu", "parameters"}
        if extra:
            raise ScenarioError(f"{path}: [instances.{name}] has unknown key(s) {sorted(extra)}")
        instances[name] = Instance(name, str(spec["fmu"]), dict(spec.get("parameters", {})))
    if not instances:
        raise ScenarioError(f"{path}: no [instances.*] tables")
    return instances


def _shared(table, instances, path):
    """The [shared] table checked: {name: {"value": v, "to": [(instance, param)]}}."""
    out = {}
    for name, spec in table.items():
        if not isinstance(spec, dict) or set(spec) != {"value", "to"}:
            raise ScenarioError(f"{path}: shared.{name} must read {{ value = ..., to = "
                                "[\"instance.param\", ...] }")
        targets = []
        for text in spec["to"]:
            inst, _, param = str(text).partition(".")
            if inst not in instances or not param:
                raise ScenarioError(f"{path}: shared.{name} names {text!r}, not an "
                                    f"'instance.param' of the scenario{suggest(inst, instances)}")
            targets.append((inst, param))
        out[name] = {"value": spec["value"], "to": targets}
    return out


def set_step_size(scenario, step_size):
    """Replace the scenario's communication step [s] (``run --step-size``): > 0, a whole number of
    nanoseconds, and the stop time a whole number of steps of it."""
    step = float(step_size)
    if not (step > 0.0 and math.isfinite(step)):
        raise ScenarioError(f"--step-size {step_size}: the step must be a finite number > 0 s")
    if abs(step * 1e9 - round(step * 1e9)) > 1e-3:
        raise ScenarioError(f"--step-size {step_size}: not a whole number of nanoseconds")
    ratio = scenario.stop_time / step
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        raise ScenarioError(f"--step-size {step_size}: the stop time {scenario.stop_time:g} s is "
                            "not a whole number of steps of it")
    scenario.step_size = step
    return scenario


def parse_override(text):
    """``instance.param=value`` -> (instance, param, value); the value is read as TOML (numbers,
    true/false, "strings", [lists]) and otherwise taken as a bare string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ScenarioError(f"--set {text!r} must read INSTANCE.PARAM=VALUE")
    key, raw = text.split("=", 1)
    instance, param = key.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return instance.strip(), param.strip(), value


def apply_overrides(scenario, overrides):
    """Apply ``--set`` texts to the scenario's instance parameters (checked later against the FMU)."""
    for text in overrides or []:
        instance, param, value = parse_override(text)
        if instance == "shared" and "shared" not in scenario.instances:
            if param not in scenario.shared:
                raise ScenarioError(f"--set {text}: the scenario shares no {param!r}"
                                    f"{suggest(param, scenario.shared)}; shared: "
                                    f"{', '.join(scenario.shared) or 'none'}")
            scenario.shared[param]["value"] = value
            continue
        if instance not in scenario.instances:
            raise ScenarioError(f"--set {text}: no instance {instance!r}"
                                f"{suggest(instance, scenario.instances)}; instances: "
                                f"{', '.join(scenario.instances)}")
        scenario.instances[instance].parameters[param] = value
        scenario.overridden.add((instance, param))
    return scenario
