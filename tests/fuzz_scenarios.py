"""Mutated scenario files, validated and run: the driver of tests/test_fuzz_scenarios.py.

``python tests/fuzz_scenarios.py --seed S --count N --out DIR`` takes the built-in scenarios, makes
N mutated copies (each one to three mutations, seeded: a line deleted, a value swapped for one of
another type, a line duplicated), validates each in this process (``load`` with a 5 s stop time,
then every check against the FMUs), and runs every distinct one that validates for 5 s through
the CLI (``cosim.cli.run_cli``, in-process). Half the runs find an older file at their --out, half
of those with --force. It prints one JSON line: the counts and every failure, where a failure is

- an exception that is not a one-line ScenarioError naming the file (a traceback),
- a run that exits other than 0 or 2, or 2 without exactly one error line, or with an
  'internal error',
- exit 0 with a wrong log (a topic per instance, 1 + steps messages each at epoch + k h, the end
  record 'completed') or without --force over an older file,
- a file lost or changed: the scenario file, an older --out after anything but exit 0 with
  --force, or anything else left in the run's folder.

A case that runs longer than 120 s ends the process with the tracebacks of every thread (a hang).
"""

import argparse
import contextlib
import faulthandler
import io
import json
import random
import re
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASES = ["demo", "paper-attitude-model4", "paper-attitude-ar", "paper-attitude-miscal",
         "demo-faults"]
WEIGHTS = [4, 3, 3, 1, 2]
#: demo-faults: the demo scenario with [[faults]] tables (one of each kind) to mutate
FAULTS = """
[[faults]]
signal = "truth.sigma_BN"
start = 1.0
stop = 2.0
kind = "stuck"

[[faults]]
signal = "orbit.r_SN_N[1]"
start = 0.0
stop = 3.0
kind = "offset"
value = 1.0e6

[[faults]]
signal = "css.I[3]"
start = 2.0
stop = 4.0
kind = "nan"
"""

#: values of every TOML type, for the type swaps
VALUES = ['"text"', '""', "3", "-1", "0", "0.5", "1e-300", "1e12", "nan", "inf", "true", "false",
          "[1.0, 2.0]", "[]", '["a", "b"]', "{ a = 1 }", "2018-06-01T00:00:00Z", '"2018-13-01"',
          '"orbit.B_N -> truth.B_N"', "[[1.0, 0.0], [0.0, 1.0]]", "2", "0.29"]

_KEY_VALUE = re.compile(r"^(\s*[\w\"\[\].-]+\s*=\s*)(.+?)(\s*#.*)?$")
_ARRAY_ITEM = re.compile(r'"[^"]*"')
_INLINE_ITEM = re.compile(r"(\w+\s*=\s*)([^,}]+)")


def mutate(text, rng):
    """One mutated copy of ``text`` and the names of the mutations made."""
    lines = text.splitlines()
    made = []
    for _ in range(rng.choice([1, 1, 2, 3])):
        kind = rng.choice(["delete", "swap", "swap", "duplicate"])
        i = rng.randrange(len(lines))
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        else:
            lines[i] = _swap(lines[i], rng)
        made.append(kind)
    return "\n".join(lines) + "\n", made


def _swap(line, rng):
    """The line with one value (a key's, an inline table's, or an array item) of another type."""
    new = rng.choice(VALUES)
    items = list(_INLINE_ITEM.finditer(line))
    if items and "{" in line and rng.random() < 0.5:
        m = rng.choice(items)
        return line[:m.start(2)] + new + line[m.end(2):]
    m = _KEY_VALUE.match(line)
    if m and rng.random() < 0.7:
        return m.group(1) + new + (m.group(3) or "")
    strings = list(_ARRAY_ITEM.finditer(line))
    if strings:
        m = rng.choice(strings)
        return line[:m.start()] + new + line[m.end():]
    return new


def _one_line(text):
    return "\n" not in text.strip()


def validate(path):
    """(None, scenario) if ``path`` validates for a 5 s run, else (message, None); raises on
    anything that is not a configuration error (a ValueError: ScenarioError and the models' own
    ConfigError; anything else is a traceback, for the caller)."""
    from cosim.runtime.master import check
    from cosim.runtime.scenario import load

    try:
        sc = load(path, stop_time=5.0)
        check(sc)
        return None, sc
    except ValueError as exc:
        return str(exc), None


def cli(*args):
    from cosim.cli import run_cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = run_cli([str(a) for a in args])
        except SystemExit as exc:
            status = exc.code
    return status, out.getvalue(), err.getvalue()


def check_log(path, sc):
    """'' if the log at ``path`` is the complete log of ``sc`` over 5 s, else what is wrong."""
    from cosim.runtime import scene
    from cosim.runtime.mcapread import read_log
    from fmus.common.utc import UtcEpoch

    log = read_log(path)
    if not log.complete or log.damage:
        return f"log not complete: {log.problem}"
    expected = {f"/{n}" for n in sc.instances} | ({"/tf"} if sc.tf else set()) | {"/timing"}
    # the review scene's topics, from the outputs each instance's topic holds
    outputs = {t[1:]: list(log.topics[t].schema.get("properties", {})) for t in log.topics
               if t[1:] in sc.instances}
    expected |= scene.topics(sc, outputs)
    if set(log.topics) != expected:
        return f"topics {sorted(log.topics)} != {sorted(expected)}"
    t0 = UtcEpoch.parse(sc.epoch_utc).unix_ns()
    h_ns = round(sc.step_size * 1e9)
    times = [t0 + k * h_ns for k in range(sc.steps + 1)]
    for name, topic in log.topics.items():
        per_time = len(sc.tf) if name == "/tf" else 1
        expect = times[1:] if name == "/timing" else times        # /timing: steps 1 .. N
        if sorted(set(topic.log_times)) != expect or len(topic.log_times) != per_time * len(expect):
            return f"{name}: {len(topic.log_times)} messages, not {per_time} at each of " \
                   f"{len(expect)} times"
    end = log.metadata.get("albedo-cosim-end", {})
    if end.get("status") != "completed":
        return f"end record {end}"
    return ""


def run_case(i, path, sc, folder, failures, counts):
    """Run a validated scenario for 5 s through the CLI and check everything about it."""
    out = folder / "run.mcap"
    older = b"an older log" if i % 2 == 0 else None
    force = i % 4 == 0
    if older:
        out.write_bytes(older)
    text = path.read_bytes()
    status, stdout, stderr = cli("run", path, "--out", out, "--stop-time", "5",
                                 *(["--force"] if force else []))
    counts[f"exit {status}"] = counts.get(f"exit {status}", 0) + 1
    problem = ""
    errors = [line for line in stderr.splitlines() if "error" in line]
    if status == 0:
        if older and not force:
            problem = "exit 0 over an older file without --force"
        else:
            problem = check_log(out, sc)
    elif status == 2:
        if len(errors) != 1 or "internal error" in stderr:
            problem = f"exit 2 without one error line: {stderr!r}"
        elif older and out.read_bytes() != older:
            problem = "exit 2 changed the older --out"
    else:
        problem = f"exit {status}: {stderr[-500:]!r}"
    left = sorted(p.name for p in folder.iterdir()) 
    wanted = sorted([path.name] + (["run.mcap"] if status == 0 or older else []))
    if not problem and left != wanted:
        problem = f"files left: {left}, not {wanted}"
    if not problem and path.read_bytes() != text:
        problem = "the scenario file changed"
    if problem:
        failures.append({"case": i, "file": str(path), "status": status, "problem": problem})
    for p in folder.iterdir():
        if p != path:
            p.unlink()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    folder = Path(args.out)
    texts = {name: (ROOT / "cosim" / "scenarios" / f"{name}.toml").read_text()
             for name in BASES if name != "demo-faults"}
    texts["demo-faults"] = texts["demo"] + FAULTS
    failures, counts, seen = [], {}, set()
    started = time.perf_counter()
    from cosim.runtime.build import SLAVES
    from cosim.runtime.fmucache import project_fmu
    for model in SLAVES:          # built before any FMU is hosted here (see tests/test_bad_input)
        project_fmu(model)
    timings = {"validate": 0.0, "run": 0.0}
    for i in range(args.count):
        faulthandler.dump_traceback_later(120, exit=True)
        base = rng.choices(BASES, WEIGHTS)[0]
        text, made = mutate(texts[base], rng)
        case = folder / f"case{i:05d}"
        case.mkdir()
        path = case / f"{base}-{i:05d}.toml"
        path.write_text(text)
        t0 = time.perf_counter()
        try:
            message, sc = validate(path)
        except Exception as exc:                       # not a ScenarioError: a traceback
            failures.append({"case": i, "file": str(path), "problem":
                             f"{type(exc).__name__}: {exc}", "mutations": made})
            continue
        finally:
            timings["validate"] += time.perf_counter() - t0
        if message is not None:
            counts["refused"] = counts.get("refused", 0) + 1
            if not _one_line(message) or path.name not in message:
                failures.append({"case": i, "file": str(path), "problem":
                                 f"message not one line naming the file: {message!r}"})
            continue
        counts["valid"] = counts.get("valid", 0) + 1
        try:
            key = json.dumps(tomllib.loads(text), sort_keys=True, default=str)
        except Exception:
            key = text
        if key in seen:
            counts["valid, run before"] = counts.get("valid, run before", 0) + 1
            continue
        seen.add(key)
        t0 = time.perf_counter()
        run_case(i, path, sc, case, failures, counts)
        timings["run"] += time.perf_counter() - t0
    faulthandler.cancel_dump_traceback_later()
    print(json.dumps({"cases": args.count, "counts": counts, "failures": failures,
                      "seconds": round(time.perf_counter() - started, 1),
                      "timings": {k: round(v, 1) for k, v in timings.items()}}))


if __name__ == "__main__":
    main()
