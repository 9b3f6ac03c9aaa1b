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
    scene = { filter = "filter" }          # the instances of /scene (default: orbit, truth, css,
                                           # ar, filter where they exist); scene = false: none
    scene_every = 10                       # /scene at every 10th step only (default 1: each step)

    [[faults]]                             # a fault on an output, as its readers receive it
    signal = "css.I[3]"                    # INSTANCE.OUTPUT
    start = 100.0                          # s
    stop = 200.0                           # s, after start
    kind = "offset"                        # "nan" | "stuck" | "offset"
    value = 0.1                            # the offset added (kind = "offset")

Every key, its type, range and meaning is in :data:`cosim.runtime.validate.SCHEMA`; :func:`load`
checks a file against it (and the command line's ``--seed``, ``--stop-time``, ``--step-size``
with it) before anything else. Built-in scenarios live in ``cosim/scenarios/`` and are named
without the ``.toml``.
"""

import difflib
import tomllib
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
    scene: object = None                            # [log] scene: None, False or {role: inst}
    scene_every: int = 1                            # [log] scene_every: /scene every N steps
    shared: dict = field(default_factory=dict)      # name -> {"value": v, "to": [(inst, param)]}
    overridden: set = field(default_factory=set)    # (instance, param) set by --set
    faults: list = field(default_factory=list)      # the [[faults]] tables, checked
    source: str = ""                                # how messages name the file
    origins: dict = field(default_factory=dict)     # (instance, param) -> where its value came from
    notes: list = field(default_factory=list)       # what loading decided, for the run's notes
    overrides: list = field(default_factory=list)   # the --set texts applied, in order

    def origin(self, instance, param):
        """Where the value of ``instance.param`` came from, for a message: the file and key, or
        the --set that gave it (the file alone when neither gave it)."""
        return self.origins.get((instance, param)) or self.source or str(self.path)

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


DEFAULT_EPOCH = "2018-06-01T00:00:00Z"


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


def load(scenario, seed=None, stop_time=None, step_size=None, text=None):
    """Load a scenario from a path or a built-in name; ``seed``, ``stop_time`` [s] and
    ``step_size`` [s] (the command line's) override the file's. Everything is checked against the
    schema of :mod:`cosim.runtime.validate` first; a ScenarioError names what is wrong. ``text``:
    the scenario's TOML as given (a run's log keeps it), read as if it were the file ``scenario``
    (whose folder relative paths start from), which then need not exist."""
    from .validate import check_data

    builtin = builtin_scenarios()
    path = Path(scenario)
    if str(scenario) in builtin:
        path = builtin[str(scenario)]
        source = f"built-in scenario {scenario}"
    elif text is not None:
        source = str(path)
    elif not path.is_file():
        raise ScenarioError(f"unknown scenario {scenario!r}: neither a file nor a built-in "
                            f"scenario{suggest(scenario, builtin)}; built-in: "
                            f"{', '.join(builtin)}")
    else:
        source = str(path)
    try:
        text = path.read_text() if text is None else text
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot be read ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML ({exc})") from None
    origins = {}
    for key, value, option in (("seed", seed, "--seed"), ("stop_time", stop_time, "--stop-time"),
                               ("step_size", step_size, "--step-size")):
        if value is not None:
            data[key] = value
            origins[key] = f"{option} {value!r}"
    check_data(data, source, origins)
    instances = {name: Instance(name, spec["fmu"], dict(spec.get("parameters", {})))
                 for name, spec in data["instances"].items()}
    connections = [parse_connection(c, source) for c in data.get("connections", [])]
    shared = {name: {"value": spec["value"],
                     "to": [tuple(t.strip().split(".", 1)) for t in spec["to"]]}
              for name, spec in data.get("shared", {}).items()}
    step, log = float(data.get("step_size", 1.0)), data.get("log", {})
    stop = float(data.get("stop_time", 600.0))
    sc = Scenario(name=data.get("name", path.stem), text=text, path=path,
                  epoch_utc=data.get("epoch_utc", DEFAULT_EPOCH), step_size=step,
                  stop_time=stop, seed=int(data.get("seed", 0)), instances=instances,
                  connections=connections, description=data.get("description", ""),
                  allow_embedded_map=data.get("allow_embedded_map", False),
                  build=dict(data.get("build", {})),
                  tf={k: v.strip() for k, v in log.get("tf", {}).items()},
                  scene=log.get("scene"), scene_every=int(log.get("scene_every", 1)),
                  shared=shared, faults=[dict(f) for f in data.get("faults", [])], source=source)
    for name, inst in instances.items():
        for param in inst.parameters:
            sc.origins[(name, param)] = f"{source}: instances.{name}.parameters.{param}"
    for key, spec in shared.items():
        for target in spec["to"]:
            sc.origins.setdefault(target, f"{source}: shared.{key}")
    return sc


def parse_override(text):
    """``instance.param=value`` -> (instance, param, value); the value is read as TOML (numbers,
    true/false, "strings", [lists]) and otherwise taken as a bare string."""
    import re

    key, eq, raw = str(text).partition("=")
    instance, dot, param = key.strip().partition(".")
    name = r"[A-Za-z_][A-Za-z0-9_]*"
    if not eq or not dot or not re.fullmatch(name, instance.strip()) or not re.fullmatch(
            rf"{name}(\[[0-9]+(,[0-9]+)?\])?", param.strip()):
        raise ScenarioError(f"--set {text!r} must read INSTANCE.PARAM=VALUE (e.g. "
                            "--set truth.seed=7 or --set 'css.albedo_model=\"lookup\"')")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return instance.strip(), param.strip(), value


def apply_overrides(scenario, overrides):
    """Apply ``--set`` texts to the scenario's instance parameters (checked later against the FMU).

    ``INSTANCE.epoch_utc=...`` sets the run's epoch (one epoch per run: every instance and the
    log's times follow it)."""
    from .validate import SCHEMA, check_value

    value_schema = SCHEMA["properties"]["shared"]["additionalProperties"]["properties"]["value"]
    for text in overrides or []:
        instance, param, value = parse_override(text)
        scenario.overrides.append(text)
        check_value(value_schema, value, f"--set {text}")
        if instance == "shared" and "shared" not in scenario.instances:
            if param not in scenario.shared:
                raise ScenarioError(f"--set {text}: the scenario shares no {param!r}"
                                    f"{suggest(param, scenario.shared)}; shared: "
                                    f"{', '.join(scenario.shared) or 'none'}")
            scenario.shared[param]["value"] = value
            for target in scenario.shared[param]["to"]:
                scenario.origins[target] = f"--set {text}"
            continue
        if instance not in scenario.instances:
            raise ScenarioError(f"--set {text}: no instance {instance!r}"
                                f"{suggest(instance, scenario.instances)}; instances: "
                                f"{', '.join(scenario.instances)}")
        if param == "epoch_utc":
            check_value(SCHEMA["properties"]["epoch_utc"], value, f"--set {text}")
            scenario.notes.append(f"--set {text}: the run's epoch is {value} (was "
                                  f"{scenario.epoch_utc}), for every instance and the log's times")
            scenario.epoch_utc = value
            for inst in scenario.instances.values():
                inst.parameters.pop("epoch_utc", None)
            scenario.overridden.add((instance, param))
            scenario.origins[(instance, param)] = f"--set {text}"
            continue
        scenario.instances[instance].parameters[param] = value
        scenario.overridden.add((instance, param))
        scenario.origins[(instance, param)] = f"--set {text}"
    return scenario
