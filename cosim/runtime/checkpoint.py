"""Checkpoints of a run, stored in its own MCAP log, and the digest that guards a resume.

``albedo-cosim run ... --checkpoint-every S`` stores, every S simulated seconds (a whole number of
steps), the whole state of the run in the log as one MCAP attachment named
``albedo-cosim-checkpoint`` (media type :data:`MEDIA_TYPE`, log time = the step's time):

- every FMU's state, from ``fmi2GetFMUstate`` + ``fmi2SerializeFMUstate`` (FMI 3: the same calls
  of FMI 3), as the FMU serialises it;
- the master's own state: the step index, the output values it holds (those it hands over on the
  delayed connections of a loop), and a fault plan's held values where the scenario has one;
- the digests that a resume checks: of each FMU (its archive's members, less the two build stamps
  of modelDescription.xml, ``guid`` and ``generationDateAndTime``, so that a rebuild of the same
  sources with the same options has the same digest) and of the scenario as run (epoch, step
  size, every parameter value applied, seeds included, connections, execution order, delays,
  frames, scene, faults, FMI versions, stepping: everything but the stop time, which a resume may
  change);
- what a resume needs to set the run up again: the scenario's text and where it came from, the
  master seed, the ``--set`` overrides, the FMI version.

Why attachments, not a topic: a checkpoint is a binary record of the whole run at one moment, not
a signal. Attachments are MCAP's records for such files: they stay out of the message stream (no
viewer plays them, the topics and their message counts stay those of a run without checkpoints),
are written outside the chunks, straight to the file, and the summary indexes them.

Crash safety: before a checkpoint the log's chunk in progress is finished and written
(:meth:`cosim.runtime.mcaplog.McapLog.flush`), then the attachment is written, both straight to
the OS: a process killed (SIGKILL) after a checkpoint leaves that checkpoint and every message up
to it in the file (a power cut may lose what the OS had not yet put on the disk).

The attachment's data is zstd-compressed (with its checksum): 8 bytes ``ACKPT001``, a 4-byte
little-endian length, a JSON header, then the blobs it lists (the values as little-endian float64,
one block per instance, then each FMU's state), each with its SHA-256.

Default (``--checkpoint-every`` not given): runs of :data:`AUTO_FROM_S` s (an hour) or longer
store one every :data:`AUTO_EVERY_S` s; shorter runs none. Measured on paper-attitude-ar
(``benchmarks/bench_checkpoint.py``, timed inside the run): a checkpoint of its five FMUs takes
about 4.5 ms to write and 10.3 kB of the log, the digests at the set-up about 0.06 s; a step takes
5-9 ms here, so one checkpoint every 600 steps costs about 0.1 % of the run, and a run killed
outright loses at most 600 steps (a few seconds at these speeds, a minute at 100 ms a step); a
run of less than an hour takes less than half a minute here and is simply run again.
"""

import hashlib
import json
import math
import re
import struct
import zipfile
from pathlib import Path

from .scenario import ScenarioError

NAME = "albedo-cosim-checkpoint"
MEDIA_TYPE = "application/vnd.albedo-cosim.checkpoint+zstd"
MAGIC = b"ACKPT001"
FORMAT = 1

#: the default: runs of at least this stop time [s] store a checkpoint every AUTO_EVERY_S [s]
AUTO_FROM_S = 3600.0
AUTO_EVERY_S = 600.0


class CheckpointError(ScenarioError):
    """A checkpoint cannot be written or used (the message says why and what to do)."""


# --- digests -----------------------------------------------------------------------------------
_STAMPS = re.compile(rb'\s(guid|generationDateAndTime)="[^"]*"')


def fmu_digest(path):
    """SHA-256 (hex) of an FMU's content: every archive member's name and bytes, in name order,
    modelDescription.xml without its build stamps (guid, generationDateAndTime), and without the
    compiled ``__pycache__/*.pyc`` files: they are derived from the sources digested beside them
    (checked against their hash when loaded), and marshal does not write the same bytes in every
    build."""
    digest = hashlib.sha256()
    with zipfile.ZipFile(path) as z:
        for name in sorted(z.namelist()):
            if name.endswith(".pyc") and "/__pycache__/" in f"/{name}":
                continue
            data = z.read(name)
            if name == "modelDescription.xml":
                data = _STAMPS.sub(b"", data)
            digest.update(name.encode() + b"\0" + len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


def scenario_as_run(master, params, wiring):
    """What a run is, less its stop time: the dict the scenario digest is taken of."""
    sc = master.scenario
    return {"epoch_utc": sc.epoch_utc, "step_size_s": repr(sc.step_size),
            "instances": {n: sc.instances[n].fmu for n in sc.instances},
            "parameters": {n: {k: repr(v) for k, v in sorted(params[n].items())}
                           for n in sorted(params)},
            "connections": [c.text for c in sc.connections], "order": wiring["order"],
            "delayed": wiring["delayed"], "tf": sc.tf, "scene": sc.scene,
            "faults": sc.faults, "stepping": master.stepping,
            # only when it thins the scene: the digests of runs without it stay as they were
            **({"scene_every": sc.scene_every} if sc.scene_every != 1 else {}),
            "fmi_versions": {n: master.instances[n].model_description.fmiVersion
                             for n in wiring["order"]}}


def digests(master, paths, params, wiring):
    """{"scenario": hex, "fmus": {instance: hex}} of a run."""
    as_run = json.loads(json.dumps(scenario_as_run(master, params, wiring), default=repr))
    text = json.dumps(as_run, sort_keys=True)
    return {"scenario": hashlib.sha256(text.encode()).hexdigest(),
            "fmus": {n: fmu_digest(p) for n, p in paths.items()}, "as_run": as_run}


def differences(old, new):
    """Lines 'what: X here, Y in the log' between two scenario_as_run dicts (parameters by
    instance.name)."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a == b:
            continue
        if key == "parameters" and isinstance(a, dict) and isinstance(b, dict):
            for inst in sorted(set(a) | set(b)):
                pa, pb = a.get(inst, {}), b.get(inst, {})
                for name in sorted(set(pa) | set(pb)):
                    if pa.get(name) != pb.get(name):
                        out.append(f"{inst}.{name} = {pb.get(name, 'not set')} here, "
                                   f"{pa.get(name, 'not set')} in the log")
        else:
            out.append(f"{key} = {json.dumps(b)} here, {json.dumps(a)} in the log")
    return out


def run_record(master):
    """How to set the run up again: the scenario's source and text, seed, step, overrides."""
    from .scenario import BUILTIN_DIR

    sc = master.scenario
    path = Path(sc.path).resolve()
    return {"builtin": path.stem if path.parent == BUILTIN_DIR.resolve() else None,
            "path": str(path), "text": sc.text, "seed": sc.seed, "step_size": sc.step_size,
            "stop_time": sc.stop_time, "overrides": list(getattr(sc, "overrides", [])),
            "fmi_version": master.fmi_version, "stepping": master.stepping}


# --- the record --------------------------------------------------------------------------------
def _faults_held(wiring):
    plan = wiring.get("faults")
    held = getattr(plan, "held", None)
    if held is None:
        return None
    return [[reader, position, float(value).hex()] for (reader, position), value in held.items()]


def pack(k, t_s, log_time_ns, every_s, digest, run, values, states, faults):
    """The attachment data of a checkpoint at step ``k``: ``values`` {instance: [float]},
    ``states`` {instance: bytes}."""
    import zstandard

    blobs, table, offset = [], {}, 0
    for kind, items in (("values", {n: struct.pack(f"<{len(v)}d", *v)
                                    for n, v in values.items()}), ("states", states)):
        table[kind] = {}
        for name, blob in items.items():
            table[kind][name] = [offset, len(blob), hashlib.sha256(blob).hexdigest()]
            blobs.append(blob)
            offset += len(blob)
    header = json.dumps({"format": FORMAT, "step": k, "time_s": t_s, "log_time_ns": log_time_ns,
                         "every_s": every_s, "digest": digest, "run": run, "blobs": table,
                         "faults_held": faults}).encode()
    raw = MAGIC + len(header).to_bytes(4, "little") + header + b"".join(blobs)
    return zstandard.ZstdCompressor(level=3, write_checksum=True).compress(raw)


class Checkpoint:
    """One checkpoint read back: ``step``, ``time_s``, ``log_time_ns``, ``every_s``, ``digest``,
    ``run``, ``values`` {instance: [float]}, ``states`` {instance: bytes}, ``faults_held``."""

    def __init__(self, data):
        import zstandard

        try:
            raw = zstandard.ZstdDecompressor().decompress(data)
        except zstandard.ZstdError as exc:
            raise CheckpointError(f"not readable ({exc})") from None
        if not raw.startswith(MAGIC):
            raise CheckpointError("not an albedo-cosim checkpoint of format 1")
        size = int.from_bytes(raw[8:12], "little")
        header = json.loads(raw[12:12 + size])
        body = raw[12 + size:]
        self.__dict__.update({k: header[k] for k in ("step", "time_s", "log_time_ns", "every_s",
                                                     "digest", "run", "faults_held")})
        out = {}
        for kind, table in header["blobs"].items():
            out[kind] = {}
            for name, (offset, length, sha) in table.items():
                blob = body[offset:offset + length]
                if len(blob) != length or hashlib.sha256(blob).hexdigest() != sha:
                    raise CheckpointError(f"the {kind} of {name!r} are damaged")
                out[kind][name] = blob
        self.values = {n: list(struct.unpack(f"<{len(b) // 8}d", b))
                       for n, b in out["values"].items()}
        self.states = out["states"]


def checkpoints_of(scan):
    """[(Checkpoint or None, why, Attachment)] of every checkpoint attachment a scanned log holds
    (:func:`cosim.runtime.mcapread.scan_log`), in time order; None with the reason for one that
    does not read."""
    out = []
    for a in scan.attachments:
        if a.name != NAME:
            continue
        try:
            out.append((Checkpoint(a.data), "", a))
        except (CheckpointError, ValueError, KeyError) as exc:
            out.append((None, str(exc), a))
    return sorted(out, key=lambda item: item[2].log_time)


# --- the master's hook -------------------------------------------------------------------------
def every_steps(every_s, step_size, option="--checkpoint-every"):
    """The checkpoint interval as a whole number of steps (>= 1); CheckpointError otherwise."""
    n = every_s / step_size
    if not (math.isfinite(n) and n >= 1.0 - 1e-9) or abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise CheckpointError(f"{option} {every_s:g}: the checkpoint interval must be a whole "
                              f"number (>= 1) of steps of {step_size:g} s")
    return int(round(n))


def auto_every(stop_time, step_size):
    """The default interval [s] for a run of ``stop_time`` [s] in steps of ``step_size`` [s]: the
    whole number of steps nearest AUTO_EVERY_S from AUTO_FROM_S on, else 0 (none)."""
    if stop_time < AUTO_FROM_S:
        return 0.0
    return max(1, round(AUTO_EVERY_S / step_size)) * step_size


class Checkpoints:
    """The hook of :class:`cosim.runtime.master.Master` that writes a checkpoint every ``every_s``
    simulated seconds (0: none) into the run's log."""

    def __init__(self, every_s, option="--checkpoint-every"):
        self.every_s = float(every_s)
        self.option = option
        self.every = 0
        self.log = self.master = None
        self.digest = self.run = None
        self.t0_ns = self.h_ns = 0
        self.written = []                   # the steps checkpointed
        self.seconds = 0.0                  # the time spent writing them [s]

    def prepare(self, master, paths, params, wiring):
        sc = master.scenario
        if self.every_s > 0.0:
            self.every = every_steps(self.every_s, sc.step_size, self.option)
        self.digest = digests(master, paths, params, wiring)
        self.run = run_record(master)

    def begin(self, master, log, wiring):
        from fmus.common.utc import UtcEpoch

        sc = master.scenario
        self.master, self.log = master, log
        self.h_ns = int(round(sc.step_size * 1e9))
        self.t0_ns = UtcEpoch.parse(sc.epoch_utc, "epoch_utc").unix_ns()
        return 0

    def after_step(self, k, wiring):
        if self.every and k % self.every == 0 and self.log is not None:
            self.write(k, wiring)

    def write(self, k, wiring):
        """The checkpoint of step ``k`` (the state at t = k h) into the log."""
        import time

        started = time.perf_counter()
        states = {}
        for name in wiring["order"]:
            fmu = self.master.instances[name]
            state = fmu.get_state()
            try:
                states[name] = fmu.serialize_state(state)
            finally:
                fmu.free_state(state)
        values = {n: list(wiring["values"][n]) for n in wiring["order"]}
        t_ns = self.t0_ns + k * self.h_ns
        data = pack(k, k * self.master.scenario.step_size, t_ns, self.every_s, self.digest,
                    self.run, values, states, _faults_held(wiring))
        self.log.flush()                    # every message up to step k in the file first
        self.log.attach(NAME, t_ns, MEDIA_TYPE, data)
        self.written.append(k)
        self.seconds += time.perf_counter() - started


def restore(master, wiring, checkpoint):
    """Every FMU's state, the master's values and a fault plan's held values from
    ``checkpoint``."""
    for name in wiring["order"]:
        fmu = master.instances[name]
        state = fmu.deserialize_state(checkpoint.states[name])
        try:
            fmu.set_state(state)
        finally:
            fmu.free_state(state)
        fmu.time = checkpoint.time_s
        wiring["values"][name] = list(checkpoint.values[name])
    plan = wiring.get("faults")
    if checkpoint.faults_held is not None and getattr(plan, "held", None) is not None:
        plan.held.clear()
        plan.held.update({(r, p): float.fromhex(v) for r, p, v in checkpoint.faults_held})


__all__ = ["NAME", "MEDIA_TYPE", "AUTO_FROM_S", "AUTO_EVERY_S", "Checkpoint", "CheckpointError",
           "Checkpoints", "auto_every", "checkpoints_of", "digests", "every_steps", "fmu_digest",
           "pack", "restore"]
