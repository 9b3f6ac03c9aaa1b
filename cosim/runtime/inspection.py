"""``albedo-cosim inspect``: what a log, an FMU or a scenario holds, printed for a reader.

- a log (:func:`log`): complete / incomplete / damaged (and where), time span, topics with their
  message counts and schemas, metadata records;
- an FMU (:func:`fmu`): its parameters with type, default, unit, allowed values and meaning, then
  its inputs and outputs (vectors and matrices as one row each);
- a scenario (:func:`scenario`): checked as a run would check it, then each instance's
  parameters with the value the run applies (and where it comes from: the scenario, --set, the
  master, or the FMU's default) beside the unit and allowed values.
"""

import json
import zipfile
from datetime import datetime, timezone

from .validate import choices_of, range_of, unit_of


def is_fmu(path):
    try:
        with zipfile.ZipFile(path) as z:
            return "modelDescription.xml" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def _utc(ns):
    return datetime.fromtimestamp(ns // 10**9, timezone.utc).strftime(
        "%Y-%m-%dT%H:%M:%S") + f".{ns % 10**9 // 10**6:03d}Z"


def log(path, say=print):
    """Print the summary of the MCAP log at ``path``; returns the exit status (2: not a log)."""
    from .mcapread import read_log

    data = read_log(path)
    if not data.complete and not data.topics and not data.metadata:
        raise ValueError(f"{path} is not an MCAP log ({data.problem or 'nothing readable'})")
    if data.damage:
        state = f"DAMAGED ({len(data.damage)} damaged part(s); everything else recovered)"
    elif data.complete:
        state = "complete"
    else:
        state = f"INCOMPLETE (no summary; {data.problem or 'ended early'})"
    say(f"{path}: {state}")
    for line in data.damage:
        say(f"  damage: {line}")
    times = [t for topic in data.topics.values() for t in topic.log_times[:1] + topic.log_times[-1:]]
    if times:
        start, end = min(times), max(times)
        say(f"time span: {_utc(start)} .. {_utc(end)} ({(end - start) / 1e9:g} s)")
    say(f"{'topic':16s} {'messages':>9s}  schema")
    for name, topic in sorted(data.topics.items()):
        say(f"{name:16s} {len(topic.messages):9d}  {topic.schema_name} "
            f"({len(topic.schema.get('properties', {}))} fields)")
    for name, record in data.metadata.items():
        say(f"metadata {name}:")
        for key, value in record.items():
            say(f"  {key}: {_metadata_text(key, value)}")
    return 0


def _metadata_text(key, value):
    if key == "scenario":
        return f"{len(value.splitlines())} lines of TOML"
    text = value if len(value) < 200 else value[:200] + " ..."
    try:
        parsed = json.loads(value)
        if isinstance(parsed, (dict, list)):
            dumped = json.dumps(parsed)
            text = dumped[:200] + (" ..." if len(dumped) > 200 else "")
    except ValueError:
        pass
    return text


def _groups(variables):
    """[(display name, [variables])]: a vector's or matrix's elements as one group, in order."""
    groups, order = {}, []
    for v in variables:
        base = v.name.split("[", 1)[0] if v.name.endswith("]") else v.name
        if base not in groups:
            groups[base] = []
            order.append(base)
        groups[base].append(v)
    out = []
    for base in order:
        members = groups[base]
        if len(members) == 1 and not members[0].name.endswith("]"):
            out.append((base, members))
        else:
            last = members[-1].name[len(base):]
            out.append((f"{base}{last}", members))
    return out


def _number_text(value):
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    if number == int(number) and abs(number) < 1e15:
        return str(int(number))
    return f"{number:.10g}"


def allowed(var):
    """The allowed values of a parameter as text: a range, a choice, true | false."""
    if var.type == "Boolean":
        return "true | false"
    if var.type == "String":
        choices = choices_of(var)
        return " | ".join(choices) if choices else "text"
    if var.type in ("Real", "Integer"):
        low, high = range_of(var)
        if low is not None and high is not None:
            return f"{_number_text(low)} .. {_number_text(high)}"
        if low is not None:
            return f">= {_number_text(low)}"
        if high is not None:
            return f"<= {_number_text(high)}"
        return "finite" if var.type == "Real" else "32-bit integer"
    return var.type


def meaning(var):
    """A variable's description without the '[unit] ' prefix and the '(one of: ...)' suffix."""
    text = var.description or ""
    if text.startswith("[") and "]" in text:
        text = text[text.index("]") + 1:].strip()
    if "(one of:" in text:
        text = text[:text.rindex("(one of:")].strip()
    for suffix in (", x", ", y", ", z", ", w"):
        if text.endswith(suffix):
            text = text[:-len(suffix)]
    if ", element " in text:
        text = text[:text.rindex(", element ")]
    return text


def _value_text(members, values=None):
    """The default (or given) value of a group, as the scenario file would write it."""
    def one(v):
        given = values.get(v.name) if values is not None else None
        if given is not None:
            return json.dumps(given) if isinstance(given, (str, bool)) else _number_text(given)
        if v.type == "String":
            return json.dumps(v.start or "")
        if v.type == "Boolean":
            return str(v.start).lower() if v.start is not None else "false"
        return _number_text(v.start) if v.start is not None else "-"
    if len(members) == 1 and not members[0].name.endswith("]"):
        return one(members[0])
    cells = [one(v) for v in members]
    if "," in members[0].name:
        cols = int(members[-1].name.rsplit(",", 1)[1].rstrip("]"))
        rows = [cells[i:i + cols] for i in range(0, len(cells), cols)]
        return "[" + ", ".join("[" + ", ".join(r) + "]" for r in rows) + "]"
    return "[" + ", ".join(cells) + "]"


def _table(rows, say):
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        say("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1])


def parameter_rows(md, values=None, sources=None):
    """Rows (name, type, default, unit, allowed, meaning) of an FMU's parameters; with ``values``
    ({scalar: value}) and ``sources`` ({name: where it came from}) the value a run applies and
    where it came from (default: the FMU's own) instead of the default."""
    head = ("name", "type", "default", "unit", "allowed", "meaning") if values is None else \
        ("name", "type", "value", "from", "unit", "allowed", "meaning")
    rows = [head]
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    for name, members in _groups(params):
        var = members[0]
        row = [name, var.type, _value_text(members, values)]
        if values is not None:
            row.append((sources or {}).get(name.split("[")[0], "default"))
        rows.append(tuple(row + [unit_of(var) or "-", allowed(var), meaning(var)]))
    return rows


def fmu(path, say=print):
    """Print an FMU's parameters (type, default, unit, allowed values, meaning), inputs and
    outputs; returns 0."""
    from .hostless import NEEDS_STARTS, split_description
    from .validate import Described

    md = Described(path, path.stem).model_description
    kind = "co-simulation" if md.coSimulation is not None else "model exchange"
    say(f"{path.name}: {md.modelName} (FMI {md.fmiVersion} {kind})")
    model, host = split_description(getattr(md, "description", None))
    if model:
        say(f"  {model}")
    if host:
        say("  runs in any FMI host, with or without Python in it, on the machine it was built on "
            "(modelDescription.xml says which Python it starts)" if host.startswith(NEEDS_STARTS[0])
            else "  runs in Python hosts only (modelDescription.xml says why)")
    say("parameters:")
    _table(parameter_rows(md), say)
    for causality in ("input", "output"):
        variables = [v for v in md.modelVariables if v.causality == causality]
        say(f"{causality}s:" if variables else f"{causality}s: none")
        if not variables:
            continue
        rows = [("name", "type", "unit", "meaning")]
        rows += [(name, members[0].type, unit_of(members[0]) or "-", meaning(members[0]))
                 for name, members in _groups(variables)]
        _table(rows, say)
    return 0


def scenario(name, say=print):
    """Check the scenario ``name`` as a run would, then print each instance's parameters with the
    values a run applies; returns 0."""
    from .master import Master, resolve_fmu
    from .scenario import load
    from .validate import describe_all, preflight

    sc = load(name)
    master = Master(sc, None, say=lambda line: None)
    paths = {n: resolve_fmu(sc, spec.fmu) for n, spec in sc.instances.items()}
    params = preflight(master, paths)
    described = describe_all(paths)
    say(f"{sc.source}: {sc.name}, epoch {sc.epoch_utc}, {sc.steps} steps of {sc.step_size:g} s "
        f"({sc.stop_time:g} s), master seed {sc.seed}, {len(sc.instances)} instances, "
        f"{len(sc.connections)} connections")
    for note in master.notes:
        say(f"  note: {note}")
    for inst, d in described.items():
        md = d.model_description
        say(f"instance {inst} ({md.modelName}, {paths[inst].name}):")
        sources = {}
        for param in params[inst]:
            base = param.split("[")[0]
            if (inst, base) in sc.origins:
                origin = sc.origins[(inst, base)]
                sources[base] = "--set" if origin.startswith("--set") else (
                    "shared" if ": shared." in origin else "scenario")
            elif base in ("epoch_utc", "seed"):
                sources[base] = "master"
        _table(parameter_rows(md, params[inst], sources), say)
    return 0


__all__ = ["fmu", "log", "scenario", "is_fmu", "allowed", "meaning", "parameter_rows"]
