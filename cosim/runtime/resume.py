"""``albedo-cosim resume LOG.mcap --out NEW.mcap [--at T] [--stop-time S]``: a run continued from
a checkpoint of its own log (:mod:`cosim.runtime.checkpoint`).

The log is read record by record (:func:`cosim.runtime.mcapread.scan_log`), so a log cut short by
SIGKILL or damaged on disk serves as well as a complete one. The checkpoint is the last one at or
before T (default: the last in the log). The run is set up again from the checkpoint's own record
(the scenario's text, its master seed, its ``--set`` overrides, the FMI version), refused with
the reason when the scenario file or the built-in scenario changed, when an FMU's digest or the
scenario as run differs from the checkpoint's, or when the log lost messages before the
checkpoint. NEW holds the complete run from t = 0: the messages (and checkpoints) of LOG up to the
checkpoint, copied byte for byte, then the continued run, with the same checkpoint interval;
its metadata record ``albedo-cosim-resume`` says from which log and checkpoint it continues.
"""

import sys
from pathlib import Path

from .checkpoint import (NAME, CheckpointError, Checkpoints, checkpoints_of, differences,
                         restore)
from .mcapread import FROM_STEP_ONE_TOPICS, scan_log


def choose(path, at=None):
    """(checkpoint, scan) of the last readable checkpoint of the log ``path`` at or before ``at``
    [s] (None: the last); CheckpointError saying what the log holds otherwise."""
    scan = scan_log(path)
    if scan is None:
        raise CheckpointError(f"{path} is not an MCAP log (no MCAP magic at its start)")
    found = checkpoints_of(scan)
    readable = [c for c, _, _ in found if c is not None]
    if not readable:
        why = f" ({len(found)} damaged: {found[0][1]})" if found else ""
        raise CheckpointError(f"{path} holds no readable checkpoint{why}; a run stores them with "
                              "--checkpoint-every S")
    picks = readable if at is None else [c for c in readable
                                         if c.time_s <= at + 1e-9 * max(1.0, abs(at))]
    if not picks:
        times = ", ".join(f"{c.time_s:g}" for c in readable[:8])
        raise CheckpointError(f"--at {at:g}: {path} has no checkpoint at or before t = {at:g} s "
                              f"(its checkpoints: t = {times}{' ...' if len(readable) > 8 else ''} s)")
    return picks[-1], scan


def scenario_of(checkpoint, stop_time=None):
    """The scenario of the run that wrote ``checkpoint``, set up again from its record (the stop
    time ``stop_time`` [s] if given); CheckpointError if its file or built-in text changed."""
    from .scenario import apply_overrides, builtin_scenarios, load

    run = checkpoint.run
    stop = run["stop_time"] if stop_time is None else stop_time
    if stop < checkpoint.time_s - 1e-9 * max(1.0, stop):
        raise CheckpointError(f"--stop-time {stop:g}: the run would end before the checkpoint's "
                              f"t = {checkpoint.time_s:g} s; give a later stop time or an "
                              "earlier checkpoint (--at T)")
    if run["builtin"]:
        name = run["builtin"]
        path = builtin_scenarios().get(name)
        if path is None or path.read_text() != run["text"]:
            raise CheckpointError(f"the built-in scenario {name} is not the one that wrote the "
                                  "checkpoint (this albedo-cosim has another version of it); "
                                  "resume with the albedo-cosim that ran it")
        sc = load(name, seed=run["seed"], stop_time=stop, step_size=run["step_size"])
    else:
        path = Path(run["path"])
        if path.is_file() and path.read_text() != run["text"]:
            raise CheckpointError(f"the scenario file {path} changed since it wrote the "
                                  "checkpoint; restore it, or move it away to resume with the "
                                  "scenario the log holds")
        sc = load(path, seed=run["seed"], stop_time=stop, step_size=run["step_size"],
                  text=None if path.is_file() else run["text"])
    return apply_overrides(sc, run["overrides"])


class Resume(Checkpoints):
    """The master's hook of a resumed run: checks the digests before the log is opened, copies
    the old log up to the checkpoint into the new one, restores the state, steps on from there
    and stores checkpoints at the same interval."""

    def __init__(self, checkpoint, scan, source, say=None):
        super().__init__(checkpoint.every_s)
        self.checkpoint, self.scan, self.source = checkpoint, scan, Path(source)
        self._say = say or (lambda line: print(line, file=sys.stderr))
        self._held = []                 # the master's notes, kept back until the checks pass

    def say(self, line):
        """The master's notes: held back while the checks may still refuse (one line then)."""
        if self._held is None:
            self._say(line)
        else:
            self._held.append(line)

    def prepare(self, master, paths, params, wiring):
        super().prepare(master, paths, params, wiring)
        old, new = self.checkpoint.digest, self.digest
        for name in sorted(set(old["fmus"]) | set(new["fmus"])):
            a, b = old["fmus"].get(name), new["fmus"].get(name)
            if a != b:
                raise CheckpointError(
                    f"instance {name!r}: its FMU ({paths.get(name, 'none')}) is not the one that "
                    f"wrote the checkpoint (digest {str(b)[:12]} here, {str(a)[:12]} in the log); "
                    "resume with the same FMUs (the albedo-cosim version and build options that "
                    "ran it)")
        if old["scenario"] != new["scenario"]:
            lines = differences(old["as_run"], new["as_run"]) if "as_run" in old else []
            shown = "; ".join(lines[:3]) + (f"; and {len(lines) - 3} more" if len(lines) > 3
                                            else "")
            raise CheckpointError(
                "the scenario as run here differs from the one that wrote the checkpoint "
                f"({shown or 'digest ' + new['scenario'][:12] + ' here'}); resume where the run "
                "ran (the same albedo maps at hand, the same environment)")
        self._check_complete(master)
        held, self._held = self._held, None
        self._say(f"resuming {self.source} from its checkpoint at t = "
                  f"{self.checkpoint.time_s:g} s (step {self.checkpoint.step})")
        for line in held:
            self._say(line)

    def _check_complete(self, master):
        """Every topic of the old log has a message at each step from 0 to the checkpoint."""
        from fmus.common.utc import UtcEpoch

        sc, cp = master.scenario, self.checkpoint
        t0 = UtcEpoch.parse(sc.epoch_utc, "epoch_utc").unix_ns()
        h = int(round(sc.step_size * 1e9))
        topics = {}
        for cid, t, _ in self.scan.messages:
            if t <= cp.log_time_ns:
                topics.setdefault(cid, set()).add(t)
        expected = {t0 + j * h for j in range(cp.step + 1)}
        stepped = expected - {t0}
        for cid, times in topics.items():
            topic = self.scan.channels[cid].topic if cid in self.scan.channels else cid
            wanted = stepped if topic in FROM_STEP_ONE_TOPICS else expected
            if times != wanted:
                lost = sorted(wanted - times)
                what = (f"from t = {(lost[0] - t0) / 1e9:g} s on" if lost else "at other times")
                raise CheckpointError(f"{self.source}: {topic} lacks messages before the "
                                      f"checkpoint at t = {cp.time_s:g} s ({what}; the log is "
                                      f"damaged: {'; '.join(self.scan.damage[:1]) or 'see inspect'})"
                                      "; resume from an earlier checkpoint with --at T")
        if not topics:
            raise CheckpointError(f"{self.source}: no message before the checkpoint at "
                                  f"t = {cp.time_s:g} s")

    def begin(self, master, log, wiring):
        super().begin(master, log, wiring)
        cp = self.checkpoint
        log.metadata("albedo-cosim-resume", {
            "from_log": str(self.source.resolve()), "checkpoint_step": str(cp.step),
            "checkpoint_time_s": repr(cp.time_s), "scenario_digest": cp.digest["scenario"]})
        self._copy(log)
        restore(master, wiring, cp)
        self.written.append(cp.step)
        return cp.step

    def _copy(self, log):
        """The old log's messages and checkpoints up to the checkpoint, bytes unchanged."""
        limit = self.checkpoint.log_time_ns
        ids = log.channel_ids()
        channels = {}
        for cid, channel in self.scan.channels.items():
            if channel.topic not in ids:
                raise CheckpointError(f"{self.source}: topic {channel.topic} is not a topic of "
                                      "the scenario as run here")
            channels[cid] = ids[channel.topic]
        attachments = sorted((a for a in self.scan.attachments
                              if a.name == NAME and a.log_time <= limit), key=lambda a: a.log_time)
        j = 0
        for cid, t, data in self.scan.messages:
            if t > limit:
                continue
            while j < len(attachments) and attachments[j].log_time < t:
                self._attach(log, attachments[j])
                j += 1
            log.write_raw(channels[cid], t, data)
        for a in attachments[j:]:
            self._attach(log, a)

    @staticmethod
    def _attach(log, a):
        log.flush()
        log.attach(a.name, a.log_time, a.media_type, a.data)


def resume(log_path, out, at=None, stop_time=None, progress=None, say=None):
    """Continue the run of ``log_path`` from its checkpoint at or before ``at`` [s] (default: the
    last) to ``stop_time`` [s] (default: the run's), logging the whole run to ``out`` (a path or
    an OutputFile); returns (RunSummary, the checkpoint)."""
    from .master import run

    checkpoint, scan = choose(log_path, at)
    sc = scenario_of(checkpoint, stop_time)
    hook = Resume(checkpoint, scan, log_path, say)
    summary = run(sc, out, progress=progress, say=hook.say, stepping=checkpoint.run["stepping"],
                  fmi_version=checkpoint.run["fmi_version"], checkpoints=hook)
    return summary, checkpoint


__all__ = ["Resume", "choose", "resume", "scenario_of"]
