"""The co-simulation master: FMI 2.0 co-simulation FMUs on FMPy, wired from a scenario.

Stepping is Gauss-Seidel. The instances are ordered from the connection graph (declaration order
breaks ties); where the connections form a loop, the instance that comes first in the scenario
goes first and its inputs from later instances of the loop take the previous step's value (a
one-step delay), which the master reports. At step k every instance advances from t = k h to
(k + 1) h, time always computed from the integer k; inputs are set just before an instance steps,
from the outputs its sources have at that moment.

Every instance is instantiated with logging on; an FMI call that fails raises :class:`RunError`
carrying the instance, the time and the FMU's own log lines; instances are freed in ``finally``.
"""

import functools
import math
import os
import platform
import signal
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path

from fmus.common.utc import UtcEpoch

from .fmi import FmuError, open_instance
from .mcaplog import McapLog, quaternion_of
from . import scene
from .faults import FaultPlan, parse_faults
from .outputs import OutputFile
from .scenario import ScenarioError, suggest
from .stopping import NAMES, stop_flag
from .validate import albedo_map, check_parameter, preflight


class RunError(RuntimeError):
    """A run failed while stepping. Attributes: ``instance``, ``time``, ``step``, ``log``."""

    def __init__(self, message, instance=None, time=None, step=None, log=()):
        super().__init__(message)
        self.instance, self.time, self.step, self.log = instance, time, step, list(log)


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT (Ctrl-C), SIGTERM or SIGHUP; ``summary`` tells how far it got (the
    log is finished cleanly; None if it stopped before stepping) and ``signum`` which signal."""

    def __init__(self, summary, signum=signal.SIGINT):
        super().__init__("interrupted")
        self.summary = summary
        self.signum = signum


@dataclass
class RunSummary:
    path: str
    steps: int                      # communication steps completed
    planned: int
    order: list
    delayed: list                   # connection texts that use the previous step's value
    notes: list = field(default_factory=list)
    seconds: float = 0.0            # the whole run, set-up included
    loop_seconds: float = 0.0       # the stepping loop alone
    interrupted: bool = False
    first: int = 0                  # the step it started from (resumed: its checkpoint's)
    log: object = None              # a finished run with keep: LogData of the kept topics


def package_versions():
    """{package: version} for the log's metadata, looked up once per process (14 ms, for every
    run of a campaign's worker)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=None)
def _package_versions():
    out = {"python": platform.python_version()}
    for name in ("albedo-cosim", "fmpy", "pythonfmu", "pythonfmu3", "numpy", "scipy", "sgp4",
                 "mcap"):
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def resolve_fmu(scenario, spec, fmi_version=2, albedo_map=None):
    """Path of the FMU an instance names: a project model (built or reused, as an FMI
    ``fmi_version`` FMU, with the scenario's ``[build]`` options; ``albedo_map`` bundles that map
    instead of the scenario's) or a file (whichever FMI version it is)."""
    from .fmucache import is_project_fmu, project_fmu

    if is_project_fmu(spec):
        build = scenario.build
        constellation = build.get("constellation") or None
        if constellation and constellation.endswith(".toml") and not Path(constellation).is_absolute():
            constellation = str((scenario.path.parent / constellation).resolve())
        return project_fmu(spec, constellation, albedo_map or build.get("albedo_map") or None,
                           fmi_version)
    path = Path(spec)
    if not path.is_absolute():
        here = scenario.path.parent / path
        path = here if here.exists() else Path.cwd() / path
    if not path.is_file():
        from .build import SLAVES
        raise ScenarioError(f"{scenario.source or scenario.path}: FMU {spec!r} is neither a "
                            f"project FMU{suggest(spec, SLAVES)} "
                            f"({', '.join(SLAVES)}) nor a file")
    return path


def _shape(var_name, variables):
    """The shape of the vector (n,) or matrix (n, m) whose elements ``variables`` names
    ``var_name[i]`` or ``var_name[i,j]``; None if there is none."""
    indices = [v[len(var_name) + 1:-1].split(",") for v in variables
               if v.startswith(var_name + "[") and v.endswith("]")]
    indices = [i for i in indices if all(part.isdigit() for part in i)]
    if not indices or len({len(i) for i in indices}) != 1:
        return None
    return tuple(max(int(i[d]) for i in indices) for d in range(len(indices[0])))


def _expand(var_name, value, variables):
    """{scalar name: value} for a parameter value that may be a vector or a matrix; a list whose
    length is not the vector's (or the matrix's rows and columns) raises ScenarioError with
    both."""
    if isinstance(value, list):
        shape = _shape(var_name, variables)
        given = (len(value),) + ((len(value[0]),) if value and isinstance(value[0], list) else ())
        ragged = len(given) == 2 and any(not isinstance(r, list) or len(r) != given[1]
                                         for r in value)
        if shape is not None and (given != shape or ragged):
            def text(dims):
                return " x ".join(map(str, dims))
            raise ScenarioError(f"{var_name} has {text(shape)} elements; the value given has "
                                f"{'rows of different lengths' if ragged else text(given)}: "
                                f"{value!r}")
        out = {}
        for i, item in enumerate(value):
            if isinstance(item, list):
                for j, cell in enumerate(item):
                    out[f"{var_name}[{i + 1},{j + 1}]"] = cell
            else:
                out[f"{var_name}[{i + 1}]"] = item
        return out
    return {var_name: value}


_TYPES = {"Real": (float, int), "Integer": (int,), "Boolean": (bool,), "String": (str,),
          "Enumeration": (int,)}


def check_value(instance, var, value):
    """The value converted for the variable's type, or a ScenarioError naming both."""
    kind = var.type
    ok = isinstance(value, _TYPES.get(kind, (object,))) and not (
        kind in ("Real", "Integer") and isinstance(value, bool))
    if not ok:
        article = "an" if kind[0] in "AEIOU" else "a"
        raise ScenarioError(f"{instance}.{var.name} takes {article} {kind}; {value!r} "
                            f"({type(value).__name__}) does not fit")
    if kind == "Real" and not math.isfinite(float(value)):
        raise ScenarioError(f"{instance}.{var.name} = {value!r}: a finite number is required")
    if kind == "Integer" and not -2**31 <= value < 2**31:
        raise ScenarioError(f"{instance}.{var.name} = {value!r}: an FMI Integer is 32 bits "
                            f"({-2**31} .. {2**31 - 1})")
    return value


class Master:
    """Runs one scenario. ``Master(scenario, log_path=None, progress=None, say=None)``.

    ``progress(k, steps)`` is called now and then; ``say(line)`` receives the master's notes
    (execution order, delays, fall-backs), by default on stderr. ``checkpoints``: an object that
    stores and restores the run's state (:mod:`cosim.runtime.checkpoint`): its ``prepare(master,
    paths, params, wiring)`` runs after the set-up, before the log is opened (a refusal leaves
    nothing written), ``begin(master, log, wiring)`` after the initialisation (returning the step
    to start from: 0, or a checkpoint's, whose log it has copied), ``after_step(k, wiring)`` after
    step k is logged. ``keep(topic, schema name)``: the instance topics whose messages the
    summary of a finished run holds as ``RunSummary.log`` (the LogData that
    ``read_log(path, keep)`` would return, from the bytes written, without reading the file back);
    with ``log_path`` None and ``keep`` given, no file is written and only those topics are
    encoded (a campaign's run, read for its metrics).
    """

    def __init__(self, scenario, log_path=None, progress=None, say=None, instance_factory=None,
                 stepping="gauss-seidel", fmi_version=2, checkpoints=None, keep=None):
        if stepping not in ("gauss-seidel", "jacobi"):
            raise ScenarioError(f"stepping={stepping!r}: choose 'gauss-seidel' or 'jacobi'")
        # jacobi: every instance steps on the outputs all instances had at the start of the step
        # (the semantics of libcosim's fixed-step algorithm and FMPy's simulate_ssp)
        if fmi_version not in (2, 3):
            raise ScenarioError(f"fmi_version={fmi_version!r}: choose 2 or 3")
        self.stepping = stepping
        self.scenario = scenario
        # the FMI version of the project FMUs the scenario names (FMU files are what they are)
        self.fmi_version = fmi_version
        # FmuInstance (FMI 2) or Fmu3Instance (FMI 3), as each FMU declares; the benchmark passes
        # a factory that calls the slave classes directly
        self.instance_factory = instance_factory or open_instance
        self.log_path = log_path
        self.progress = progress
        self.say = say or (lambda line: print(line, file=sys.stderr))
        self.checkpoints = checkpoints
        self.keep = keep
        self.notes = []
        self.instances = {}
        self.shared = {}

    def note(self, line):
        self.notes.append(line)
        self.say(line)

    # --- set-up ------------------------------------------------------------------------------------
    def _parameters(self, name, fmu):
        """{scalar variable: value} for an instance: epoch, derived seed, then the scenario's."""
        sc = self.scenario
        spec = sc.instances[name]
        values = {}
        if "epoch_utc" in fmu.variables and fmu.variables["epoch_utc"].causality == "parameter":
            values["epoch_utc"] = sc.epoch_utc
        if "seed" in fmu.variables and fmu.variables["seed"].type == "Integer" \
                and "seed" not in spec.parameters:
            values["seed"] = sc.instance_seed(name)
        for param, value in {**sc.shared_for(name), **spec.parameters}.items():
            try:
                values.update(self._parameter(name, fmu, param, value))
            except ScenarioError as exc:
                raise ScenarioError(f"{sc.origin(name, param)}: {exc}") from None
        albedo_map(self, name, fmu, values)
        return values

    @staticmethod
    def _parameter(name, fmu, param, value):
        """{scalar variable: value} of one parameter, checked against the FMU's variables: name,
        causality, type, size, and any declared range or allowed values."""
        out = {}
        if isinstance(value, list) and _shape(param, fmu.variables) is None \
                and param in fmu.variables:
            var = fmu.variables[param]
            raise ScenarioError(f"{name}.{param} is a scalar {var.type}; {value!r} is an array")
        for scalar, item in _expand(param, value, fmu.variables).items():
            var = fmu.variables.get(scalar)
            if var is None:
                settable = sorted({v.name.split("[")[0] for v in fmu.variables.values()
                                   if v.causality in ("parameter", "input")})
                raise ScenarioError(f"{name}.{scalar}: instance {name!r} "
                                    f"({fmu.model_description.modelName}) has no such "
                                    f"variable{suggest(scalar.split('[')[0], settable)}")
            if var.causality not in ("parameter", "input"):
                raise ScenarioError(f"{name}.{scalar} is an {var.causality} and cannot be set")
            out[scalar] = check_value(name, var, item)
            check_parameter(f"{name}.{scalar}", var, item)
        return out

    def _shared_check(self, params):
        """{shared name: {"instance.param": value}}, and a note where the targets disagree (a
        target set on its own): the estimators then assume another value than the sensors."""
        out = {}
        for key, spec in self.scenario.shared.items():
            applied = {f"{inst}.{param}": params[inst].get(param) for inst, param in spec["to"]}
            out[key] = applied
            if len({repr(v) for v in applied.values()}) > 1:
                self.note(f"shared {key} differs between its targets: " + ", ".join(
                    f"{t} = {v!r}" for t, v in applied.items()) + f" (shared value "
                    f"{spec['value']!r}); the instances do not assume the same value")
        return out

    def _connections(self):
        """[(source, [source vars], target, [target vars], text)] with vectors expanded."""
        out = []
        fed = {}                                  # (target, input) -> the connection feeding it
        for c in self.scenario.connections:
            ends = []
            for inst, var, causality in ((c.source, c.source_var, "output"),
                                         (c.target, c.target_var, "input")):
                fmu = self.instances[inst]
                if var in fmu.variables:
                    names = [var]
                else:                             # a vector var[i] or a matrix var[i,j]
                    names = [v for v in fmu.variables if v.startswith(var + "[")
                             and _shape(var, [v]) is not None]
                if not names:
                    bases = sorted({v.name.split("[")[0] for v in fmu.variables.values()
                                    if v.causality == causality})
                    raise ScenarioError(f"connection {c}: instance {inst!r} has no {causality} "
                                        f"{var!r}{suggest(var, bases)}")
                for n in names:
                    if fmu.variables[n].causality != causality:
                        raise ScenarioError(f"connection {c}: {inst}.{n} is an "
                                            f"{fmu.variables[n].causality}, not an {causality}")
                    if fmu.variables[n].type != "Real":
                        raise ScenarioError(f"connection {c}: {inst}.{n} is not Real")
                ends.append(names)
            if len(ends[0]) != len(ends[1]):
                hint = (" (a photodiode vector: the two FMUs were built from different "
                        "constellations; build both from the same constellation file)"
                        if c.source_var.startswith("I") and c.target_var.startswith("I") else "")
                raise ScenarioError(f"connection {c}: {c.source}.{c.source_var} has "
                                    f"{len(ends[0])} components, {c.target}.{c.target_var} has "
                                    f"{len(ends[1])}{hint}")
            for n in ends[1]:
                if (c.target, n) in fed:
                    raise ScenarioError(f"{c.target}.{n} is fed twice: by {fed[c.target, n]} and "
                                        f"by {c}; an input takes one connection")
                fed[c.target, n] = c.text
            out.append((c.source, ends[0], c.target, ends[1], c.text))
        return out

    def _order(self, connections):
        """Execution order and the set of delayed connection texts (one-step delay in loops)."""
        names = list(self.scenario.instances)
        sources = {n: set() for n in names}
        for src, _, dst, _, _ in connections:
            if src != dst:
                sources[dst].add(src)
        order, done, delayed = [], set(), []
        while len(order) < len(names):
            ready = [n for n in names if n not in done and sources[n] <= done]
            if ready:
                pick = ready[0]
            else:
                pick = next(n for n in names if n not in done)
                loop = sorted(sources[pick] - done, key=names.index)
                for src, _, dst, _, text in connections:
                    if dst == pick and src in loop:
                        delayed.append(text)
            order.append(pick)
            done.add(pick)
        for src, _, dst, _, text in connections:
            if src == dst:
                delayed.append(text)
        return order, delayed

    # --- the run -----------------------------------------------------------------------------------
    def run(self):
        """Run the scenario; SIGINT (Ctrl-C), SIGTERM or SIGHUP stops it between two steps, the
        log finished with its end record."""
        with stop_flag() as stop:
            # only a flag: a KeyboardInterrupt raised inside an FMU's Python code would become
            # an FMI fatal error and kill that instance
            return self._run(stop)

    def _output(self):
        """The OutputFile of the log (from a path: a new file, an existing one refused)."""
        if self.log_path is None or isinstance(self.log_path, OutputFile):
            return self.log_path
        return OutputFile(self.log_path, option=None)

    def _run(self, stop):
        sc = self.scenario
        h = sc.step_size
        h_ns = int(round(h * 1e9))
        if h_ns < 1 or abs(h_ns - h * 1e9) > 1e-3:
            raise ScenarioError(f"step_size {h} s is not a whole number of nanoseconds")
        t0_ns = UtcEpoch.parse(sc.epoch_utc, "epoch_utc").unix_ns()
        steps = sc.steps
        output = self._output()
        log = summary = end = None          # end: (status, reason) of a run that stopped early
        started = time.perf_counter()
        for line in getattr(sc, "notes", ()):
            self.note(line)
        try:
            paths, params, wiring = self._set_up()
            if self.checkpoints is not None:
                self.checkpoints.prepare(self, paths, params, wiring)
            log = self._new_log(output)
            if log is not None:
                record, timing = self._log_layout(log, wiring, t0_ns, h_ns)
                log.metadata("albedo-cosim", self._metadata(paths, params, wiring))
            else:
                record = timing = None
            self._initialise(params, wiring)
            first = self.checkpoints.begin(self, log, wiring) if self.checkpoints else 0
            if record and not first:
                record(0, wiring["values"])
            summary = RunSummary(str(self.log_path), first, steps, wiring["order"],
                                 wiring["delayed"], self.notes, first=first)
            if stop["asked"]:                   # a signal during the set-up: the log holds t = 0
                raise KeyboardInterrupt
            self._step_all(wiring, record, summary, stop, timing)
            return summary
        except FmuError as exc:
            done = summary.steps if summary else 0
            end = ("failed", f"{exc.call} of instance '{exc.instance}' failed")
            if log is not None:
                log.metadata("albedo-cosim-failure", {"instance": exc.instance, "call": exc.call,
                                                      "time_s": repr(exc.time), "step": str(done),
                                                      "fmu_log": exc.log[-50:]})
            kept = "kept" if summary is not None else "not written"
            raise RunError(f"{exc} (after {done} of {steps} steps; the log up to t = "
                           f"{done * h:g} s is {kept})", exc.instance, exc.time,
                           done if summary is not None else None, exc.log) from None
        except KeyboardInterrupt as exc:
            if summary is not None:
                summary.interrupted = True
            signum = stop["signum"] or getattr(exc, "signum", signal.SIGINT)
            end = ("interrupted", stop["asked"] or NAMES.get(signum, "Ctrl-C (SIGINT)"))
            raise Interrupted(summary, signum) from None
        finally:
            self.close()
            if log is not None:
                self._log_end(log, summary, end, steps, h, started)
                log.finish()
            if output is not None:
                self._settle(output, summary, end, steps)
            self._keep_summary(log, summary, end, steps)
            if summary is not None:
                summary.seconds = time.perf_counter() - started

    def _new_log(self, output):
        """The run's McapLog: on the output file; with ``keep`` and no output, a log without a
        file (the kept topics in memory only); else None."""
        if output is not None:
            return McapLog(os.dup(output.open()))
        return McapLog(None) if self.keep is not None else None

    def _keep_summary(self, log, summary, end, steps):
        """``summary.log`` of a run that finished with ``keep``: the kept topics, decoded."""
        if log is not None and self.keep is not None and summary is not None and end is None \
                and summary.steps == steps:
            from .mcapread import kept_log
            summary.log = kept_log(summary.path, log.kept(), log.written_metadata)

    @staticmethod
    def _settle(output, summary, end, steps):
        """The log into place: complete at the target; a run that stepped and stopped early kept
        (beside an old file, which stays); one that never stepped not written at all."""
        if summary is None:
            output.discard()
        elif end is None and summary.steps == steps:
            summary.path = str(output.commit())
        else:
            summary.path = str(output.set_aside(end[0] if end else "failed"))

    # --- the steps of a run ------------------------------------------------------------------------
    def _set_up(self):
        """Instantiate every FMU, check the parameters and wire them: (paths, params, wiring) with
        wiring = order, delayed connections, readers, writers, feeds, output names and indices."""
        sc = self.scenario
        paths = {name: resolve_fmu(sc, spec.fmu, self.fmi_version)
                 for name, spec in sc.instances.items()}
        self.fmu_paths = paths
        # every check against the model descriptions before any FMU is instantiated
        params = preflight(self, paths)
        for name, path in paths.items():
            self.instances[name] = self.instance_factory(path, name, logging_on=True)
        self.shared = self._shared_check(params)
        connections = self._connections()
        order, delayed = self._order(connections)
        self.note(f"execution order: {' -> '.join(order)}")
        for text in delayed:
            self.note(f"loop: {text} uses the previous step's value (one-step delay)")
        # outputs read after each step, and each input's place in its source's outputs
        outputs = {n: [v.name for v in f.model_description.modelVariables
                       if v.causality == "output" and v.type == "Real"]
                   for n, f in self.instances.items()}
        index = {n: {v: i for i, v in enumerate(outputs[n])} for n in order}
        feeds = {n: [] for n in order}            # target -> [(source, [output index])]
        inputs = {n: [] for n in order}           # target -> [input names] in feed order
        for src, src_vars, dst, dst_vars, _ in connections:
            feeds[dst].append((src, [index[src][v] for v in src_vars]))
            inputs[dst].extend(dst_vars)
        # the [[faults]] tables (checked by the validation layer at load) placed on the wiring
        plan = FaultPlan(parse_faults(sc.faults), outputs, feeds, order,
                         sc.step_size, self.stepping == "jacobi") if sc.faults else None
        for faulted in plan.unread() if plan else ():
            self.note(f"fault on {faulted}: no input reads this output; the fault changes nothing")
        wiring = {"order": order, "delayed": delayed, "outputs": outputs, "index": index,
                  "feeds": feeds, "values": {}, "faults": plan,
                  "readers": {n: self.instances[n].reader(outputs[n]) for n in order},
                  "writers": {n: self.instances[n].writer(inputs[n]) for n in order if inputs[n]}}
        return paths, params, wiring

    @staticmethod
    def _gather(wiring, name, k=None):
        """The input values of ``name``, from its sources' current outputs, with the scenario's
        faults applied for step ``k`` (None: initialisation)."""
        values, row = wiring["values"], []
        for src, picks in wiring["feeds"][name]:
            buf = values[src]
            row.extend(buf[i] for i in picks)
        plan = wiring.get("faults")
        return plan.apply(name, row, k) if plan else row

    #: whether a log gets the /timing topic (the benchmark of its cost turns it off)
    timing = True

    def _timing_layout(self, log, wiring, t0_ns, h_ns):
        """The /timing topic; returns timing(k, seconds, wall) that writes step k's message:
        ``seconds`` the instances' doStep times in execution order, ``wall`` the step's [s]."""
        write, h = log.add_timing(wiring["order"]), self.scenario.step_size

        def timing(k, seconds, wall):
            write(t0_ns + k * h_ns, k * h, seconds, wall - sum(seconds))
        return timing

    def _log_layout(self, log, wiring, t0_ns, h_ns):
        """Topics and /tf channels of the log; returns (record(k, values) that writes step k,
        timing(k, seconds, wall) that writes its /timing message, or None)."""
        sc, order, index = self.scenario, wiring["order"], wiring["index"]
        groups = {n: log.add_instance(n, self.instances[n].model_description) for n in order}
        if self.keep is not None:
            log.keep(self.keep)
        # a log without a file (log.memory) holds the kept topics only: no /tf, scene, /timing
        logged = [n for n in order if not log.memory or log.keeps(f"/{n}")]
        layout = {}
        for n in logged:
            spans = []
            for key, variables in groups[n]:
                picks = [index[n][v.name] for v in variables]
                vector = len(picks) > 1 or variables[0].name.endswith("]")
                contiguous = picks == list(range(picks[0], picks[0] + len(picks)))
                # a slice where the FMU lists a vector's components together
                spans.append((key, slice(picks[0], picks[-1] + 1) if contiguous else picks, vector))
            layout[n] = spans
        tf = []
        if sc.tf and not log.memory:
            log.add_tf()
            for frame, source in sc.tf.items():
                inst, var = source.split(".", 1)
                picks = [index[inst][v] for v in wiring["outputs"][inst] if v.split("[")[0] == var]
                if len(picks) not in (3, 4):
                    raise ScenarioError(f"log.tf.{frame} = {source}: needs a quaternion (4) "
                                        f"or MRP (3) output, found {len(picks)} components")
                tf.append((frame, inst, picks))
        scene_step = None if log.memory else scene.layout(log, sc, wiring, self.fmu_paths,
                                                           self.note)
        h, scene_every = sc.step_size, sc.scene_every

        def record(k, values):
            t_ns = t0_ns + k * h_ns
            t = k * h
            for n in logged:
                buf = values[n]
                payload = {"time": t}
                for key, where, vector in layout[n]:
                    if not vector:
                        payload[key] = buf[where.start]
                    elif isinstance(where, slice):
                        payload[key] = buf[where]
                    else:
                        payload[key] = [buf[i] for i in where]
                log.write(n, t_ns, payload)
            for frame, inst, picks in tf:
                buf = values[inst]
                log.write_tf(t_ns, frame, quaternion_of([buf[i] for i in picks]))
            if scene_step is not None:
                scene_step(t_ns, t, values, k % scene_every == 0)
        return record, (self._timing_layout(log, wiring, t0_ns, h_ns)
                         if self.timing and not log.memory else None)

    def _metadata(self, paths, params, wiring):
        sc, order = self.scenario, wiring["order"]
        seeds = {n: params[n].get("seed") for n in order if "seed" in params[n]}
        return {"scenario_name": sc.name, "scenario_file": str(sc.path), "scenario": sc.text,
                "epoch_utc": sc.epoch_utc, "step_size_s": repr(sc.step_size),
                "stop_time_s": repr(sc.stop_time), "master_seed": str(sc.seed),
                "instance_seeds": seeds, "parameters": {n: params[n] for n in order},
                "shared": self.shared, "fmus": {n: str(p) for n, p in paths.items()},
                "fmi_versions": {n: self.instances[n].model_description.fmiVersion for n in order},
                "versions": package_versions(), "order": order, "delayed": wiring["delayed"],
                "faults": [{**f.describe(), "readers": wiring["faults"].readers[f.signal]}
                           for f in wiring["faults"].faults] if wiring["faults"] else [],
                "notes": list(self.notes)}

    def _initialise(self, params, wiring):
        """Parameters, then initialisation in execution order, so that each instance sees its
        sources' t = 0 outputs."""
        values, readers, writers = wiring["values"], wiring["readers"], wiring["writers"]
        for n in wiring["order"]:
            fmu = self.instances[n]
            fmu.set(params[n])
            fmu.initialize(0.0, self.scenario.stop_time, enter_only=True)
        for n in wiring["order"]:
            if n in writers:
                for src, _ in wiring["feeds"][n]:
                    if src not in values:
                        values[src] = list(readers[src]())
                writers[n](self._gather(wiring, n))
            self.instances[n].exit_initialization()
            values[n] = list(readers[n]())

    def _step_all(self, wiring, record, summary, stop, timing=None):
        """The stepping loop: at step k every instance advances from k h to (k + 1) h, from
        ``summary.steps`` (0, or the step of the checkpoint a run resumes from) on. With
        ``timing``, each step's doStep times and wall time go to it (the wall time of step k runs
        from the end of step k - 1, so that it holds the /timing message and any checkpoint of the
        step before)."""
        steps = self.scenario.steps
        values, advance, clock = wiring["values"], self.advance, time.perf_counter
        checkpoint = self.checkpoints.after_step if self.checkpoints else None
        seconds = [0.0] * len(wiring["order"]) if timing else None
        report_every = max(1, steps // 200)
        loop_start = before = clock()
        try:
            for k in range(summary.steps, steps):
                advance(wiring, k, seconds)
                if record:
                    record(k + 1, values)
                if timing:
                    now = clock()
                    timing(k + 1, seconds, now - before)
                    before = now
                if checkpoint is not None:            # after the step's last message
                    checkpoint(k + 1, wiring)
                summary.steps = k + 1
                if self.progress is not None and (k + 1) % report_every == 0:
                    self.progress(k + 1, steps)
                if stop["asked"]:
                    raise KeyboardInterrupt
        finally:
            summary.loop_seconds = clock() - loop_start

    def advance(self, wiring, k, seconds=None):
        """Communication step ``k``: every instance advances from t = k h to (k + 1) h, each
        with its inputs from its sources' outputs at that moment (Gauss-Seidel) or at the start of
        the step (Jacobi); ``wiring["values"]`` then holds every instance's outputs at (k + 1) h.
        ``seconds`` (a list, one per instance in execution order) receives each doStep's wall
        time [s]."""
        h = self.scenario.step_size
        t = k * h
        order, values = wiring["order"], wiring["values"]
        readers, writers, gather = wiring["readers"], wiring["writers"], self._gather
        instances, clock = self.instances, time.perf_counter
        jacobi = self.stepping == "jacobi"
        if jacobi:
            for n in writers:
                writers[n](gather(wiring, n, k))
        for i, n in enumerate(order):
            if n in writers and not jacobi:
                writers[n](gather(wiring, n, k))
            if seconds is None:
                instances[n].step(t, h)
            else:
                start = clock()
                instances[n].step(t, h)
                seconds[i] = clock() - start
            if not jacobi:
                values[n] = readers[n]()[:]
        if jacobi:
            for n in order:
                values[n] = readers[n]()[:]

    # --- a host that steps the system itself (the system FMU) --------------------------------------
    def start(self):
        """Instantiate, wire and initialise every instance, without a log, for a host that steps
        the system itself with :meth:`advance` (the system FMU, :mod:`cosim.runtime.system_slave`);
        returns the wiring. :meth:`close` frees the instances."""
        try:
            _, params, wiring = self._set_up()
            self._initialise(params, wiring)
        except BaseException:
            self.close()
            raise
        return wiring

    def close(self):
        """Free every instance (last first). Idempotent."""
        for n in reversed(list(self.instances)):
            self.instances[n].close()

    @staticmethod
    def _log_end(log, summary, end, steps, h, started):
        """Where and why the run stopped, as the log's last metadata record, with the wall time
        [s] from the start of the run and of the stepping loop."""
        done = summary.steps if summary else 0
        status, why = end if end else (("completed", "stop time reached")
                                       if summary and done == steps else
                                       ("failed", "an error in the master"))
        log.metadata("albedo-cosim-end", {"status": status, "reason": why, "steps": str(done),
                                          "planned_steps": str(steps),
                                          "end_time_s": repr(done * h),
                                          "wall_s": repr(time.perf_counter() - started),
                                          "loop_wall_s": repr(summary.loop_seconds if summary
                                                              else 0.0)})


def check(scenario, fmi_version=2):
    """Every check a run of ``scenario`` makes before it instantiates an FMU (the project's FMUs
    are built if they are not cached), without running it; returns the master's notes. Raises
    ScenarioError naming what is wrong."""
    notes = []
    master = Master(scenario, None, say=notes.append, fmi_version=fmi_version)
    paths = {name: resolve_fmu(scenario, spec.fmu, fmi_version)
             for name, spec in scenario.instances.items()}
    preflight(master, paths)
    return notes


def run(scenario, out=None, progress=None, say=None, stepping="gauss-seidel", fmi_version=2,
        checkpoints=None, keep=None):
    """Run a loaded scenario, logging to ``out`` (an .mcap path, or None); returns RunSummary.
    ``fmi_version``: the project FMUs as FMI 2.0 (default) or FMI 3.0 FMUs; ``checkpoints``,
    ``keep``: see :class:`Master` (e.g. :class:`cosim.runtime.checkpoint.Checkpoints`)."""
    return Master(scenario, out, progress, say, stepping=stepping, fmi_version=fmi_version,
                  checkpoints=checkpoints, keep=keep).run()


__all__ = ["Master", "RunError", "RunSummary", "Interrupted", "check", "run"]
