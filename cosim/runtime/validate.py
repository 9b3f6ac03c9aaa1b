"""The one validation layer: scenario files and command lines, then the FMUs they name.

Two stages, both before any FMU is instantiated:

1. :func:`check_data` validates the parsed TOML of a scenario, with the command line's values
   merged in (``--stop-time``, ``--seed``, ``--step-size``), against :data:`SCHEMA`: every key
   with its type, range and meaning (JSON Schema, checked with the ``jsonschema`` library), then
   the relations between keys (:func:`_cross_checks`: a whole number of steps, a bounded number
   of steps, fault windows, names that refer to instances). The command line's own numbers go
   through the same schema (:func:`option_type`, used by argparse).
2. :func:`preflight` checks the loaded scenario against the FMUs' modelDescription.xml (read
   from the archives, nothing instantiated): every parameter's name, causality, type, range and
   allowed values, every connection's ends, causality, type, size and unit (and frame, between
   the project's FMUs), the ``[log] tf`` and ``[[faults]]`` signals, the albedo map a CssAlbedo
   instance will use, and a TLE's age against the run.

Every refusal is a :class:`~cosim.runtime.scenario.ScenarioError` (a ValueError) whose message is
one line: where the value came from (the file and key, or the command-line option), what is wrong
and what to do. The CLI prints it and exits with status 2.
"""

import datetime
import hashlib
import json
import math
import os
import re
import zipfile
from pathlib import Path

from .scenario import ScenarioError, suggest

#: a run of more steps than this is refused (at 1 ms per step it would take 28 hours)
MAX_STEPS = 100_000_000

#: the largest |t - TLE epoch| over a run, in days, for which an SGP4 orbit from a TLE is
#: accepted by default (OrbitEnvironment's tle_max_age_days; SGP4's error grows by roughly
#: 1-3 km per day from the TLE's epoch for a low orbit)
TLE_MAX_AGE_DAYS = 30.0

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
#: instance names the log gives a meaning of its own: its topics /tf and /timing, /timing's
#: ``master`` field
RESERVED_NAMES = {"tf": "/tf topic", "timing": "/timing topic", "master": "/timing field of the "
                  "master's own time"}
_SIGNAL = rf"^\s*{_NAME}\.{_NAME}(\[[0-9]+(,[0-9]+)?\])?\s*$"
_CONNECTION = rf"^\s*{_NAME}\.{_NAME}\s*->\s*{_NAME}\.{_NAME}\s*$"


def _number(what, **limits):
    return {"type": "number", "finite": True, "x-what": what, **limits}


def _integer(what, **limits):
    return {"type": "integer", "x-what": what, **limits}


def _string(what, **more):
    return {"type": "string", "x-what": what, **more}


_PARAM_VALUE = {
    "x-what": "a number, a boolean, a string, or an array of numbers (a vector) or of arrays of "
              "numbers (a matrix)",
    "anyOf": [{"type": "number", "finite": True}, {"type": "boolean"}, {"type": "string"},
              {"type": "array", "minItems": 1, "items": {"type": "number", "finite": True}},
              {"type": "array", "minItems": 1,
               "items": {"type": "array", "minItems": 1,
                         "items": {"type": "number", "finite": True}}}]}

#: the scenario file: every key, its type, range and meaning (x-what is the text errors quote)
SCHEMA = {
    "type": "object", "x-what": "a scenario (a TOML table)", "additionalProperties": False,
    "properties": {
        "name": _string("the scenario's name, a non-empty string", minLength=1),
        "description": _string("a text describing the scenario"),
        "epoch_utc": _string("the UTC epoch of t = 0 as an ISO 8601 string such as "
                             "\"2018-06-01T00:00:00Z\" (quoted)", epoch=True),
        "step_size": _number("the communication step, a finite number of seconds > 0 that is a "
                             "whole number of nanoseconds", exclusiveMinimum=0, nanoseconds=True),
        "stop_time": _number("the stop time, a finite number of seconds > 0",
                             exclusiveMinimum=0),
        "seed": _integer("the master seed, a whole number >= 0", minimum=0,
                         maximum=2**63 - 1),
        "allow_embedded_map": {"type": "boolean", "x-what": "true or false (whether a missing "
                               "albedo map may be replaced by the embedded Table 1 map)"},
        "connections": {"type": "array", "x-what": "an array of connection strings",
                        "items": _string("a connection 'instance.output -> instance.input'",
                                         pattern=_CONNECTION)},
        "build": {"type": "object", "x-what": "a table with constellation and albedo_map",
                  "additionalProperties": False,
                  "properties": {
                      "constellation": _string("a constellation file or bundled name "
                                               "(paper-6x4, one-per-face)"),
                      "albedo_map": _string("an albedo map file or catalogue name to bundle "
                                            "into CssAlbedo")}},
        "instances": {
            "type": "object", "minProperties": 1,
            "x-what": "a table of instances, one [instances.NAME] table each with fmu = \"...\"",
            "propertyNames": {"pattern": f"^{_NAME}$",
                              "x-what": "an instance name (letters, digits, _)"},
            "additionalProperties": {
                "type": "object", "required": ["fmu"], "additionalProperties": False,
                "x-what": "an [instances.NAME] table with fmu = \"...\" and optional parameters",
                "properties": {
                    "fmu": _string("a project FMU name (OrbitEnvironment, AttitudeTruth, "
                                   "CssAlbedo, ArAlbedoEstimator, AttitudeFilter) or an .fmu "
                                   "file", minLength=1),
                    "parameters": {"type": "object", "x-what": "a table of parameter values",
                                   "propertyNames": {
                                       "pattern": rf"^{_NAME}(\[[0-9]+(,[0-9]+)?\])?$",
                                       "x-what": "a parameter name"},
                                   "additionalProperties": _PARAM_VALUE}}}},
        "shared": {
            "type": "object", "x-what": "a table of shared values",
            "additionalProperties": {
                "type": "object", "required": ["value", "to"], "additionalProperties": False,
                "x-what": "{ value = ..., to = [\"instance.param\", ...] }",
                "properties": {
                    "value": _PARAM_VALUE,
                    "to": {"type": "array", "minItems": 1,
                           "x-what": "a non-empty array of \"instance.param\" strings",
                           "items": _string("an \"instance.param\" string", pattern=_SIGNAL)}}}},
        "log": {"type": "object", "additionalProperties": False,
                "x-what": "a table with tf, scene and scene_every",
                "properties": {
                    "tf": {"type": "object", "x-what": "a table frame = \"instance.output\"",
                           "propertyNames": {"pattern": f"^{_NAME}$", "x-what": "a frame name"},
                           "additionalProperties": _string(
                               "an \"instance.output\" string naming a quaternion (4) or MRP "
                               "(3) output", pattern=_SIGNAL)},
                    "scene": {
                        "x-what": "false (no /scene) or a table of the instances the review "
                                  "scene reads: orbit, truth, css, ar, filter = \"instance\" "
                                  "(\"\" leaves that part out)",
                        "anyOf": [{"const": False},
                                  {"type": "object", "additionalProperties": False,
                                   "properties": {role: _string(
                                       f"the instance of the scene's {role} (an instance name, "
                                       "or \"\" to leave it out)", pattern=f"^({_NAME})?$")
                                       for role in ("orbit", "truth", "css", "ar", "filter")}}]},
                    "scene_every": _integer("a whole number of steps >= 1: /scene is written "
                                            "at every N-th step (t = 0 included)", minimum=1)}},
        "faults": {
            "type": "array", "x-what": "an array of [[faults]] tables",
            "items": {
                "type": "object", "required": ["signal", "start", "stop", "kind"],
                "additionalProperties": False,
                "x-what": "a [[faults]] table with signal, start, stop, kind (and value)",
                "properties": {
                    "signal": _string("the \"instance.output\" the fault acts on",
                                      pattern=_SIGNAL),
                    "start": _number("the fault's start in seconds, >= 0", minimum=0),
                    "stop": _number("the fault's end in seconds, > start"),
                    "kind": {"enum": ["nan", "stuck", "offset"],
                             "x-what": "one of \"nan\", \"stuck\", \"offset\""},
                    "value": _number("the fault's value (the offset added, for kind = "
                                     "\"offset\")")}}},
    },
}

#: the command line's numbers: argparse checks them against these (the scenario's keys for the
#: options that override one)
OPTIONS = {
    "--stop-time": SCHEMA["properties"]["stop_time"],
    "--step-size": SCHEMA["properties"]["step_size"],
    "--seed": SCHEMA["properties"]["seed"],
    "--runs": _integer("a whole number of runs >= 1", minimum=1),
    "--workers": _integer("a whole number of worker processes >= 1", minimum=1),
    "--orbits": _number("a number of orbits > 0 and <= 100", exclusiveMinimum=0, maximum=100),
    "--lat": _number("a latitude in degrees, -90 to 90", minimum=-90, maximum=90),
    "--lon": _number("a longitude in degrees, -180 to 360", minimum=-180, maximum=360),
    "--alt-km": _number("an altitude in km, > 0 and <= 1000000", exclusiveMinimum=0,
                        maximum=1e6),
    "--checkpoint-every": _number("a number of simulated seconds >= 0 (0: no checkpoints)",
                                  minimum=0),
    "--at": _number("a simulated time in seconds, >= 0", minimum=0),
}


# --- the schema machinery --------------------------------------------------------------------
def _validator():
    """A Draft 2020-12 validator with three keywords of ours: finite, nanoseconds, epoch."""
    import jsonschema
    from jsonschema import validators

    def finite(validator, on, instance, schema):
        if on and isinstance(instance, float) and not math.isfinite(instance):
            yield jsonschema.ValidationError(f"{instance!r} is not finite")

    def nanoseconds(validator, on, instance, schema):
        if on and isinstance(instance, (int, float)) and not isinstance(instance, bool) \
                and math.isfinite(instance) and instance > 0:
            ns = instance * 1e9
            if round(ns) < 1 or abs(ns - round(ns)) > 1e-3:
                yield jsonschema.ValidationError(f"{instance!r} is not a whole number of ns")

    def epoch(validator, on, instance, schema):
        if on and isinstance(instance, str):
            from fmus.common.errors import ConfigError
            from fmus.common.utc import UtcEpoch
            try:
                UtcEpoch.parse(instance, "epoch_utc")
            except ConfigError as exc:
                yield jsonschema.ValidationError(str(exc))

    base = jsonschema.Draft202012Validator
    kind = validators.extend(base, {"finite": finite, "nanoseconds": nanoseconds, "epoch": epoch})
    return kind


_VALIDATORS = {}


def _validate(schema, data):
    """The errors of ``data`` against ``schema`` (a list, best first). A document found valid is
    remembered by its digest (:func:`_digest`), so that the same scenario and options checked
    again (the next run of it) skip jsonschema, whose import and checks took 0.1-0.2 s of every
    start-up; an invalid one is checked every time, for its message."""
    known = _digest(schema, data)
    if known is not None and known in _valid_documents():
        return []
    import jsonschema

    key = id(schema)
    if key not in _VALIDATORS:
        _VALIDATORS[key] = _validator()(schema)
    errors = list(_VALIDATORS[key].iter_errors(data))
    if not errors and known is not None:
        _remember_valid(known)
    return sorted(errors, key=jsonschema.exceptions.relevance, reverse=True)[:1] if errors else []


_SOURCES = []                   # the digest of this module and jsonschema's version, once
_VALID = None                   # the digests of the documents found valid, read once


def _digest(schema, data):
    """32 hex digits over ``schema``, ``data`` (values that JSON has no type for, TOML's dates,
    as their type and repr), this module's source (its keywords' code) and jsonschema's version;
    None when they do not go into JSON."""
    if not _SOURCES:
        from importlib import metadata
        try:
            version = metadata.version("jsonschema")
        except metadata.PackageNotFoundError:
            version = ""
        _SOURCES.append(hashlib.sha256(Path(__file__).read_bytes()).hexdigest() + version)
    try:
        text = json.dumps([_SOURCES[0], schema, data], sort_keys=True, allow_nan=True,
                          default=lambda v: {"\0" + type(v).__name__: repr(v)})
    except (TypeError, ValueError):
        return None
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _valid_file():
    from .fmucache import cache_root

    return cache_root().parent / "valid-documents.txt"


def _valid_documents():
    global _VALID
    if _VALID is None:
        try:
            _VALID = set(_valid_file().read_text().split())
        except (OSError, UnicodeDecodeError):
            _VALID = set()
    return _VALID


def _remember_valid(known):
    """Append ``known`` to the file of valid documents (one line, appended whole; the file is
    started anew past 1 MB). A cache that cannot be written leaves every check to jsonschema."""
    _valid_documents().add(known)
    path = _valid_file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_file() and path.stat().st_size > 1_000_000:
            path.unlink()
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{known}\n".encode())
        finally:
            os.close(fd)
    except OSError:
        pass


_KINDS = ((bool, "a boolean", lambda v: str(v).lower()), (int, "an integer", str),
          (float, "a number", repr), (str, "a string", repr), (list, "an array", repr),
          (dict, "a table", repr))


def kind_of(value):
    """How a value reads to a TOML user: 'a string "x"', 'an integer 3', 'a TOML date-time' ..."""
    for kind, name, text in _KINDS:
        if isinstance(value, kind):
            return f"{name} {_short(text(value))}"
    if isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        return f"a TOML date-time {value.isoformat()} (quote it to make it a string)"
    return f"{type(value).__name__} {_short(repr(value))}"


def _short(text, n=70):
    return text if len(text) <= n else text[:n - 4] + " ..."


def where(path):
    """A key path as the user reads it: 'instances.css.parameters.noise_std', 'faults (item 2).kind'."""
    parts = []
    for p in path:
        if isinstance(p, int) and parts:
            parts[-1] += f" (item {p + 1})"
        else:
            parts.append(str(p))
    return ".".join(parts)


def _message(error):
    """One line for a jsonschema error: the key, what it must be, what it is."""
    path = list(error.absolute_path)
    what = error.schema.get("x-what") if isinstance(error.schema, dict) else None
    key = where(path) or "the scenario"
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        extra = sorted(set(error.instance) - set(allowed))
        name = extra[0] if extra else "?"
        table = f"[{where(path)}]" if path else "the top level"
        hint = suggest(name, allowed)
        known = f"; known keys: {', '.join(allowed)}" if allowed else ""
        return f"unknown key {name!r} in {table}{hint}{known}"
    if error.validator == "required":
        missing = error.message.split("'")[1] if "'" in error.message else "a key"
        sub = error.schema.get("properties", {}).get(missing, {}).get("x-what", "")
        return f"{key} needs {missing}" + (f" ({sub})" if sub else "")
    if error.validator == "propertyNames":
        bad = error.instance if isinstance(error.instance, str) else "?"
        return f"{key}: {bad!r} is not {what or 'a valid name'}"
    if error.validator in ("pattern", "minLength"):
        return f"{key} must be {what}, not {kind_of(error.instance)}"
    if error.validator == "anyOf" and isinstance(error.instance, float) \
            and not math.isfinite(error.instance):
        return f"{key} must be a finite number, not {error.instance!r}"
    if error.validator in ("minProperties", "minItems") and not error.instance:
        return f"{key} is empty; it must be {what}"
    return f"{key} must be {what or error.message}, not {kind_of(error.instance)}"


def check_value(schema, value, name):
    """``value`` against one schema node; raises ScenarioError '<name> must be ..., not ...'."""
    errors = _validate(schema, value)
    if errors:
        text = _message(errors[0])
        raise ScenarioError(text.replace("the scenario", name, 1) if text.startswith("the scenario")
                            else f"{name}: {text}")
    return value


def option_type(option, parse):
    """An argparse ``type=`` for ``option``: ``parse(text)`` (int or float), then OPTIONS[option]."""
    import argparse

    schema = OPTIONS[option]

    def convert(text):
        try:
            value = parse(text)
        except ValueError:
            kind = "a whole number" if parse is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}; {option} takes "
                                             f"{schema['x-what']}") from None
        errors = _validate(schema, value)
        if errors:
            raise argparse.ArgumentTypeError(f"{text!r}: {option} takes {schema['x-what']}")
        return value
    convert.__name__ = option.lstrip("-").replace("-", "_")
    return convert


def seeds_type(text):
    """argparse type of ``--seeds``: a comma-separated, non-empty list of whole numbers >= 0."""
    import argparse

    items = [v.strip() for v in text.split(",")]
    if not any(items) or any(not v.isdigit() for v in items):
        raise argparse.ArgumentTypeError(f"{text!r}: --seeds takes whole numbers >= 0 separated "
                                         "by commas, e.g. 1,2,3")
    return tuple(int(v) for v in items)


def check_data(data, source, origins=None):
    """Validate the parsed scenario ``data`` (a dict). ``source``: how to name the file in
    messages; ``origins``: {top-level key: the command-line option that set it}. Raises
    ScenarioError; returns ``data``."""
    origins = origins or {}
    errors = _validate(SCHEMA, data)
    if errors:
        error = errors[0]
        path = list(error.absolute_path)
        origin = origins.get(path[0]) if path else None
        if origin:
            raise ScenarioError(f"{source}: {origin}: {_message(error)}")
        raise ScenarioError(f"{source}: {_message(error)}")
    _cross_checks(data, source, origins)
    return data


def _check_steps(data, origins, fail):
    """The stop time, a whole number of steps of at most MAX_STEPS."""
    step = data.get("step_size", 1.0)
    stop = data.get("stop_time", 600.0)
    steps = stop / step
    if steps > MAX_STEPS:
        key = "stop_time" if "stop_time" in origins else "step_size"
        fail(key, f"stop time {stop:g} s in steps of {step:g} s is {steps:.3g} steps; a run has at "
             f"most {MAX_STEPS:,} (choose a longer step_size or a shorter stop time)")
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        key = "stop_time" if "stop_time" in origins else "step_size"
        fail(key, f"stop time {stop:g} s is not a whole number of steps of {step:g} s "
             "(step_size)")


def _cross_checks(data, source, origins):
    """What one key's schema cannot say: relations between keys."""
    def fail(key, text):
        origin = origins.get(key)
        raise ScenarioError(f"{source}: {origin}: {text}" if origin else f"{source}: {text}")

    _check_steps(data, origins, fail)
    instances = data.get("instances", {})
    names = list(instances)

    def known(inst, what):
        if inst not in instances:
            fail(what, f"{what} names instance {inst!r}, which the scenario does not have"
                 f"{suggest(inst, names)}; instances: {', '.join(names)}")

    for name in names:
        if name in RESERVED_NAMES:
            fail(name, f"instances.{name}: {name!r} is the name of the log's {RESERVED_NAMES[name]}; "
                 "give the instance another name")
    for i, text in enumerate(data.get("connections", [])):
        for end in text.split("->"):
            known(end.strip().split(".")[0], f"connections (item {i + 1}) {text.strip()!r}")
    for name, spec in data.get("shared", {}).items():
        for target in spec["to"]:
            known(target.strip().split(".")[0], f"shared.{name} target {target!r}")
            if target.strip().endswith(".epoch_utc"):
                fail(name, f"shared.{name} targets {target!r}: a run has one epoch; set "
                     "epoch_utc once, at the top of the scenario")
    for frame, signal in data.get("log", {}).get("tf", {}).items():
        known(signal.strip().split(".")[0], f"log.tf.{frame} = {signal!r}")
    scene = data.get("log", {}).get("scene")
    for role, inst in (scene.items() if isinstance(scene, dict) else ()):
        if inst:
            known(inst, f"log.scene.{role} = {inst!r}")
    for i, fault in enumerate(data.get("faults", [])):
        label = f"faults (item {i + 1})"
        known(fault["signal"].strip().split(".")[0], f"{label}.signal {fault['signal']!r}")
        if not fault["stop"] > fault["start"]:
            fail(label, f"{label}: stop = {fault['stop']!r} s must be after start = "
                 f"{fault['start']!r} s")
        if fault["kind"] == "offset" and "value" not in fault:
            fail(label, f"{label}: kind = \"offset\" needs value = the offset to add")
    from .scenario import DEFAULT_EPOCH

    epoch = data.get("epoch_utc", DEFAULT_EPOCH)
    for name, spec in instances.items():
        given = spec.get("parameters", {}).get("epoch_utc")
        if given is not None and given != epoch:
            fail(name, f"instances.{name}.parameters.epoch_utc = {given!r} differs from the "
                 f"scenario's epoch_utc = {epoch!r}: a run has one epoch; set it once, at the "
                 "top of the scenario")


# --- the FMUs' model descriptions ------------------------------------------------------------
class Described:
    """What the checks need of an instance, from its model description alone (no instance):
    ``model_description`` (FMI 3 arrays seen as elements, as the master sees them), ``variables``,
    ``path``."""

    def __init__(self, path, name):
        from .fmi import describe

        md = describe(path, name)
        if md.fmiVersion.startswith("3."):
            from .fmi3 import element_view
            md = element_view(md)
        self.path = Path(path)
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}


def unit_of(var):
    """A variable's unit ('' if it has none): its unit attribute, its declared type's, or the
    '[unit]' its description starts with (the project's convention)."""
    unit = getattr(var, "unit", None) or (var.declaredType.unit if getattr(var, "declaredType", None)
                                          and getattr(var.declaredType, "unit", None) else None)
    if unit:
        return unit
    text = var.description or ""
    return text[1:text.index("]")] if text.startswith("[") and "]" in text else ""


_DIMENSIONLESS = {"", "1", "-"}

_CHOICES = re.compile(r"\(one of: ([^)]*)\)\s*$")


def choices_of(var):
    """The allowed values a String parameter declares in its description ('(one of: a | b)'), or
    None."""
    m = _CHOICES.search(var.description or "")
    return [c.strip() for c in m.group(1).split("|")] if m else None


def range_of(var):
    """(min, max) of a Real or Integer variable as floats (None where not declared)."""
    def number(v):
        try:
            return None if v in (None, "") else float(v)
        except (TypeError, ValueError):
            return None
    return number(getattr(var, "min", None)), number(getattr(var, "max", None))


def check_parameter(label, var, value):
    """A parameter value against its variable's declared range or allowed values."""
    if var.type in ("Real", "Integer") and not isinstance(value, bool):
        low, high = range_of(var)
        if (low is not None and value < low) or (high is not None and value > high):
            span = (f"{low:g} .. {high:g}" if low is not None and high is not None else
                    f">= {low:g}" if low is not None else f"<= {high:g}")
            raise ScenarioError(f"{label} = {value!r} is outside its range {span} "
                                f"[{unit_of(var) or '-'}]")
    if var.type == "String":
        allowed = choices_of(var)
        if allowed and value not in allowed:
            raise ScenarioError(f"{label} = {value!r}: choose one of {', '.join(allowed)}"
                                f"{suggest(value, allowed)}")


_DESCRIBED = {}


def describe_all(paths):
    """{instance: Described} for {instance: FMU path} (each file read once per version of it)."""
    out = {}
    for name, path in paths.items():
        st = Path(path).stat()
        key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)
        if key not in _DESCRIBED:
            _DESCRIBED[key] = Described(path, name)
        out[name] = _DESCRIBED[key]
    return out


def preflight(master, paths):
    """Every check of the scenario against its FMUs' model descriptions, before any FMU is
    instantiated; returns {instance: {scalar variable: value}}, the parameters to apply."""
    described = describe_all(paths)
    sc = master.scenario
    real, master.instances = master.instances, described
    try:
        params = {name: master._parameters(name, d) for name, d in described.items()}
        try:
            connections = master._connections()
        except ScenarioError as exc:
            raise ScenarioError(f"{sc.source}: {exc}") from None
    finally:
        master.instances = real
    _check_connection_units(sc, connections, described)
    _check_log_signals(sc, described)
    _check_orbits(sc, params, described)
    _check_estimators(sc, params, described, connections)
    return params


def _frame(name):
    """The frame a project variable's name ends in ('N', 'B', 'E') or None."""
    m = re.search(r"_([NBE])$", name.split("[")[0])
    return m.group(1) if m else None


def _check_connection_units(sc, connections, described):
    from .fmucache import is_project_fmu

    for src, src_vars, dst, dst_vars, text in connections:
        a, b = described[src].variables[src_vars[0]], described[dst].variables[dst_vars[0]]
        ua, ub = unit_of(a), unit_of(b)
        if ua and ub and ua != ub and not (ua in _DIMENSIONLESS and ub in _DIMENSIONLESS):
            raise ScenarioError(f"{sc.source}: connection {text}: {src}.{a.name.split('[')[0]} is "
                                f"in [{ua}], {dst}.{b.name.split('[')[0]} in [{ub}]; connect an "
                                "output to an input of the same unit")
        both_ours = is_project_fmu(sc.instances[src].fmu) and is_project_fmu(sc.instances[dst].fmu)
        fa, fb = _frame(a.name), _frame(b.name)
        if both_ours and fa and fb and fa != fb:
            raise ScenarioError(f"{sc.source}: connection {text}: {src}.{a.name.split('[')[0]} is "
                                f"in frame {fa}, {dst}.{b.name.split('[')[0]} in frame {fb}; "
                                "connect vectors of the same frame")


def _outputs(described, inst):
    return {v.name for v in described[inst].variables.values() if v.causality == "output"}


def _check_log_signals(sc, described):
    """[log] tf sources, [log] scene instances and [[faults]] signals name outputs of the right
    size."""
    for frame, source in sc.tf.items():
        inst, var = source.strip().split(".", 1)
        n = len([v for v in _outputs(described, inst) if v.split("[")[0] == var])
        if n not in (3, 4):
            bases = sorted({v.split("[")[0] for v in _outputs(described, inst)})
            raise ScenarioError(f"{sc.source}: log.tf.{frame} = {source}: needs a quaternion (4) "
                                f"or MRP (3) output, found {n} components"
                                f"{suggest(var, bases)}")
    from .scene import roles
    roles(sc, {name: list(_outputs(described, name)) for name in described})
    for i, fault in enumerate(getattr(sc, "faults", []) or []):
        inst, var = fault["signal"].strip().split(".", 1)
        outputs = _outputs(described, inst)
        if var not in outputs and not any(v.split("[")[0] == var for v in outputs):
            bases = sorted({v.split("[")[0] for v in outputs})
            raise ScenarioError(f"{sc.source}: faults (item {i + 1}).signal = {fault['signal']!r}:"
                                f" instance {inst!r} has no output {var!r}{suggest(var, bases)}")


def _check_orbits(sc, params, described):
    """A TLE must be within its accepted age of the whole run (OrbitEnvironment)."""
    from fmus.common.errors import ConfigError
    from fmus.orbit_env.orbit import check_tle_age, validate_tle

    for name, values in params.items():
        line1 = values.get("tle_line1")
        if not line1 or "tle_max_age_days" not in described[name].variables:
            continue
        try:
            validate_tle(line1, values.get("tle_line2", ""))
        except ConfigError as exc:
            raise ScenarioError(f"{sc.origin(name, 'tle_line1')}: {name}: {exc}") from None
        var = described[name].variables["tle_max_age_days"]
        limit = values.get("tle_max_age_days", float(var.start) if var.start else TLE_MAX_AGE_DAYS)
        try:
            check_tle_age(line1, sc.epoch_utc, sc.stop_time, limit)
        except ConfigError as exc:
            raise ScenarioError(f"{sc.origin(name, 'tle_line1')}: {name}: {exc}") from None


def _values(described, params, name):
    """{scalar parameter: value} an instance will have: its start values, then the scenario's."""
    out = {}
    for v in described[name].variables.values():
        if v.causality != "parameter" or v.start is None:
            continue
        text = str(v.start)
        out[v.name] = (text.lower() in ("true", "1") if v.type == "Boolean" else
                       int(text) if v.type == "Integer" else
                       float(text) if v.type == "Real" else text)
    out.update(params.get(name, {}))
    return out


def _check_estimators(sc, params, described, connections):
    """The attitude filter's parameter combinations (the core's own check,
    :func:`fmus.estimators.attitude_filter.check_parameters`), and a filter on photodiodes fed
    I_albedo by an ArAlbedoEstimator on the summed vector (which does not estimate it)."""
    from fmus.common.errors import ConfigError
    from fmus.estimators.attitude_filter import check_parameters

    def model(name):
        return described[name].model_description.modelName

    def fail(name, keys, exc):
        where = "; ".join(dict.fromkeys(sc.origin(name, k) for k in keys)) or sc.source
        raise ScenarioError(f"{where}: {name}: {exc}") from None

    for name in described:
        if model(name) != "AttitudeFilter":
            continue
        values = _values(described, params, name)
        try:
            check_parameters(values, values.get("albedo_in_model", False))
        except ConfigError as exc:
            given = [k for k in values if k in str(exc) and k in sc.instances[name].parameters
                     or (name, k) in sc.origins and k in str(exc)]
            fail(name, given, exc)
        photodiodes = values.get("css_measurement") == "photodiodes" and \
            values.get("sensors") != "tam" and not values.get("albedo_in_model", False)
        for src, src_vars, dst, dst_vars, _ in connections:
            if dst != name or not photodiodes or model(src) != "ArAlbedoEstimator" or not any(
                    v.startswith("I_albedo[") for v in dst_vars):
                continue
            if _values(described, params, src).get("measurement") == "vector":
                fail(name, ["css_measurement"], ConfigError(
                    f"css_measurement='photodiodes' removes {src}.I_albedo_est from each "
                    f"photodiode, but {src}.measurement='vector' does not estimate it (NaN): set "
                    f"{src}.measurement='photodiodes', or {name}.css_measurement='vector'"))


def bundles_map(path):
    """True if the FMU archive at ``path`` carries an albedo map in its resources."""
    try:
        with zipfile.ZipFile(path) as z:
            return any(n.startswith("resources/albedo_map.") for n in z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


def albedo_map(master, name, fmu, values):
    """The albedo map rule of a CssAlbedo instance (``values``: its parameters, changed in place).

    A map file named but not at hand is replaced by the embedded map only where the scenario
    allows it and only for the scenario's own map, never for one named with --set; a map file that
    is there but corrupt, or a data folder that does not exist, is always an error. albedo_model =
    "map" without a file and without a bundled map uses the embedded map only where the scenario
    allows it (and says so); else it is refused."""
    from fmus.css_albedo.data import DataError, MissingMapError, resolve

    sc = master.scenario
    if "albedo_map_file" not in fmu.variables or "albedo_model" not in fmu.variables:
        return
    model = values.get("albedo_model", fmu.variables["albedo_model"].start)
    given = values.get("albedo_map_file")
    if given:
        try:
            resolve(given)
            return
        except MissingMapError as exc:
            if not sc.allow_embedded_map or (name, "albedo_map_file") in sc.overridden:
                raise ScenarioError(f"{sc.origin(name, 'albedo_map_file')}: "
                                    f"{name}.albedo_map_file: {exc}") from None
            values["albedo_map_file"] = ""
            master.note(f"{name}: albedo map {given} is not at hand; this scenario allows the "
                        "embedded map, which is used instead (run 'albedo-cosim data fetch "
                        f"{given}' or set ALBEDO_COSIM_DATA for the real one)")
            return
        except DataError as exc:
            raise ScenarioError(f"{sc.origin(name, 'albedo_map_file')}: "
                                f"{name}.albedo_map_file: {exc}") from None
    if model != "map" or bundles_map(fmu.path):
        return
    asked = {(name, "albedo_map_file"), (name, "albedo_model")} & sc.overridden
    given = "albedo_model" in sc.instances[name].parameters or (name, "albedo_model") in {
        target for spec in sc.shared.values() for target in spec["to"]}
    if asked or (given and not sc.allow_embedded_map):
        key = "albedo_map_file" if (name, "albedo_map_file") in sc.overridden else "albedo_model"
        raise ScenarioError(f"{sc.origin(name, key)}: {name}.albedo_model = \"map\" needs a map: "
                            f"set {name}.albedo_map_file to a map file or catalogue name "
                            "('albedo-cosim data list'), or choose albedo_model = \"lookup\" or "
                            "\"constant\"")
    why = "this scenario allows the embedded map" if given else \
        "the scenario gives no albedo_model, and the FMU's default is a map"
    master.note(f"{name}: albedo_model = \"map\" without a map file; {why}: the embedded Table 1 "
                "map is used")


def input_files(sc):
    """[(path, what)] of the files a run of ``sc`` reads: the scenario file, FMU files, map files,
    a constellation file (an output may be none of them)."""
    from .fmucache import is_project_fmu

    files = [(sc.path, "the scenario file")]
    here = sc.path.parent
    for name, spec in sc.instances.items():
        if not is_project_fmu(spec.fmu):
            path = Path(spec.fmu)
            files.append((path if path.is_absolute() else here / path, f"instance {name}'s FMU"))
        value = spec.parameters.get("albedo_map_file")
        if isinstance(value, str) and value and Path(value).exists():
            files.append((Path(value), f"{name}.albedo_map_file"))
    for key in ("constellation", "albedo_map"):
        value = sc.build.get(key)
        if isinstance(value, str) and value and (here / value).exists():
            files.append((here / value, f"[build] {key}"))
    return files


__all__ = ["SCHEMA", "OPTIONS", "MAX_STEPS", "TLE_MAX_AGE_DAYS", "Described", "check_data",
           "check_value", "option_type", "seeds_type", "preflight", "input_files", "unit_of",
           "choices_of", "range_of", "kind_of", "where"]
