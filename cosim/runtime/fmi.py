"""A thin layer over FMPy's ``FMU2Slave``: safe extraction, captured logs, typed errors, names.

``FmuInstance`` is a context manager: the instance is freed and its extraction folder removed on
exit, whatever happened. Every FMI call that does not return OK raises :class:`FmuError` (or
:class:`FmuDiscard` for a discarded step), carrying the instance name, the simulation time and
the FMU's own log lines.
"""

import os
import shutil
import sys
import tempfile
import zipfile
from ctypes import c_double, c_uint
from pathlib import Path, PurePosixPath

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy import calloc, free

_STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class FmuError(RuntimeError):
    """An FMI call failed. Attributes: ``instance``, ``call``, ``time`` [s], ``status``, ``log``."""

    def __init__(self, instance, call, time, status, log):
        self.instance, self.call, self.time, self.status, self.log = instance, call, time, status, log
        when = "" if time is None else f" at t={time:g} s"
        lines = "".join(f"\n  | {line}" for line in log[-20:])
        super().__init__(f"instance '{instance}': {call} returned {status}{when}{lines}")


class FmuDiscard(FmuError):
    """The FMU discarded a step (pythonfmu reports a step that returned False this way)."""


class UnsafeArchiveError(ValueError):
    """An FMU archive member would be written outside the extraction folder."""


def safe_extract(fmu_path, target):
    """Extract the archive ``fmu_path`` into ``target``, refusing members that would escape it
    (absolute paths, ``..`` components, drive letters, symbolic links)."""
    target = Path(target).resolve()
    with zipfile.ZipFile(fmu_path) as archive:
        for info in archive.infolist():
            name = info.filename
            parts = PurePosixPath(name.replace("\\", "/")).parts
            mode = (info.external_attr >> 16) & 0o170000
            if (name.startswith(("/", "\\")) or ".." in parts or (parts and ":" in parts[0])
                    or mode == 0o120000):
                raise UnsafeArchiveError(f"{fmu_path}: archive member {name!r} would be written "
                                         f"outside {target}; refusing to extract this FMU")
            dest = (target / Path(*parts)).resolve() if parts else target
            if dest != target and target not in dest.parents:
                raise UnsafeArchiveError(f"{fmu_path}: archive member {name!r} escapes {target}")
        archive.extractall(target)
    return target


#: a file in a folder of FMUs that are never rewritten in place (the project's FMU cache,
#: :mod:`cosim.runtime.fmucache`): their instances share one extraction, kept between runs
SHARED_EXTRACTION_MARK = ".albedo-cosim-shared-extraction"


def _stamp(path):
    st = os.stat(path)
    return f"{st.st_size} {st.st_mtime_ns}\n"


def shared_extraction(fmu_path):
    """The folder ``<fmu>.unpacked`` holding the FMU extracted (made once, atomically, and reused
    while the FMU's size and time are the same) when the FMU lies in a folder marked with
    :data:`SHARED_EXTRACTION_MARK`; None otherwise. Extracting the five FMUs and removing them
    took 0.25-0.5 s of every run's start-up."""
    fmu_path = Path(fmu_path)
    if not (fmu_path.parent / SHARED_EXTRACTION_MARK).is_file():
        return None
    target, stamp = fmu_path.with_suffix(".unpacked"), _stamp(fmu_path)
    if _stamped(target, stamp):
        return target
    tmp = Path(tempfile.mkdtemp(dir=fmu_path.parent, prefix=f".{fmu_path.stem}.unpacking."))
    try:
        safe_extract(fmu_path, tmp)
        (tmp / ".stamp").write_text(stamp)
        if _stamped(target, stamp):   # another process (a second worker) made it meanwhile
            return target
        if target.exists():           # an older FMU's: set aside, never removed (a run may use it)
            try:
                target.rename(Path(tempfile.mkdtemp(dir=fmu_path.parent,
                                                    prefix=f".{target.name}.old.")) / "x")
            except OSError:
                pass
        try:
            tmp.rename(target)
        except OSError:
            if not _stamped(target, stamp):
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def _stamped(folder, stamp):
    """True if ``folder`` is an extraction of the FMU file whose stamp is ``stamp``."""
    try:
        return (folder / ".stamp").read_text() == stamp
    except OSError:
        return False


class NotAnFmuError(ValueError):
    """A file named as an FMU is not one (not a zip archive, or no modelDescription.xml)."""


def _description_file(fmu_path):
    """Where the parsed model description of an FMU in a marked folder (:func:`shared_extraction`:
    the project's FMU cache, whose files are never rewritten in place) is kept, named by the FMU's
    size and time and FMPy's version; None for any other FMU."""
    import fmpy

    fmu_path = Path(fmu_path)
    if not (fmu_path.parent / SHARED_EXTRACTION_MARK).is_file():
        return None
    try:
        st = fmu_path.stat()
    except OSError:
        return None
    return fmu_path.parent / (f".{fmu_path.stem}.description-{st.st_mtime_ns}-{st.st_size}-"
                              f"fmpy{fmpy.__version__}.pickle")


def describe(path, name="fmu"):
    """FMPy's model description of the FMU at ``path``, or :class:`NotAnFmuError` naming the
    instance and the file. For an FMU of the project's cache the description parsed (and checked
    against the schema by FMPy) at its first use is kept beside it and read back (a fresh object
    each time): parsing took 20-27 ms an FMU, twice per instance per run."""
    import pickle

    kept = _description_file(path)
    if kept is not None:
        try:
            with open(kept, "rb") as f:
                return pickle.load(f)
        except Exception:                 # not there yet, or unreadable: parsed below
            pass
    md = _read_description(path, name)
    if kept is not None:
        try:
            tmp = kept.with_name(f"{kept.name}.{os.getpid()}.tmp")
            tmp.write_bytes(pickle.dumps(md, protocol=pickle.HIGHEST_PROTOCOL))
            os.replace(tmp, kept)             # atomic: a second process reads all or nothing
        except Exception:                     # a read-only cache: parsed at every use
            pass
    return md


def _read_description(path, name):
    if not zipfile.is_zipfile(path):
        raise NotAnFmuError(f"instance '{name}': {path} is not an FMU (not a zip archive)")
    with zipfile.ZipFile(path) as z:
        if "modelDescription.xml" not in z.namelist():
            raise NotAnFmuError(f"instance '{name}': {path} is not an FMU (no "
                                "modelDescription.xml in the archive)")
    try:
        return read_model_description(str(path))
    except Exception as exc:                       # FMPy's XML and schema errors
        raise NotAnFmuError(f"instance '{name}': {path}: unreadable modelDescription.xml "
                            f"({exc})") from None


def release_bridge(library):
    """Empty a plain pythonfmu binary's handle on its interpreter state while it is loaded.

    An FMU built by pythonfmu alone (a user's FMU, not one built here) keeps that handle in a
    static that the C++ runtime destroys at exit and the binary's unload hook then releases again,
    which corrupts the heap (exit status 134; PythonFMU issues #228, #229); such a binary is never
    really unloaded before exit. Its own finaliser, called now, leaves nothing for either. The
    FMUs built here do the same in their loader (``cosim/native/loader.c``), which does not export
    the function, so for them this does nothing."""
    try:
        finalize = library.finalizePythonInterpreter
    except AttributeError:
        return
    finalize()


class FmuInstance:
    """One FMI 2.0 co-simulation instance of the FMU at ``path``, named ``name``.

    Use as ``with FmuInstance(path, "orbit") as fmu: ...``; ``fmu.set({name: value})``,
    ``fmu.get([names])``, ``fmu.initialize(start, stop)``, ``fmu.step(t, h)``.
    """

    def __init__(self, path, name, logging_on=True, model_description=None):
        self.path = Path(path)
        self.name = name
        self.log = []
        self.time = None
        self._dir = None
        if not self.path.is_file():
            raise FileNotFoundError(f"instance '{name}': no FMU at {self.path}")
        md = model_description or describe(self.path, name)
        if md.coSimulation is None:
            raise ValueError(f"instance '{name}': {self.path} is not a co-simulation FMU")
        self.model_description = self._view(md)
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self._dir, self._owned = None, True
        self._fmu = None
        self._do_step = None
        # life-cycle state: instantiated, initializing, running, error, fatal. After fatal no FMI
        # function may be called at all (pythonfmu's freeInstance then crashes the process).
        self.state = "new"
        if logging_on:      # the FMU's errors reach _on_log: the project's FMUs need not print them
            os.environ["ALBEDO_COSIM_FMU_STDERR"] = "0"
        try:
            self._dir = shared_extraction(self.path)
            if self._dir is None:
                self._dir = tempfile.mkdtemp(prefix=f"albedo_cosim_{name}_")
                safe_extract(self.path, self._dir)
            else:
                self._owned = False
            self._instantiate(md, logging_on)
            self.state = "instantiated"
        except BaseException:
            self.close()
            raise

    #: the FMI version this class hosts (the major number of modelDescription's fmiVersion)
    FMI_VERSION = 2

    def _view(self, md):
        """The model description the master sees (FMI 2: FMPy's own)."""
        if not md.fmiVersion.startswith(f"{self.FMI_VERSION}."):
            raise ValueError(f"instance '{self.name}': {self.path} is an FMI {md.fmiVersion} FMU, "
                             f"not FMI {self.FMI_VERSION} (use open_instance)")
        return md

    def _instantiate(self, md, logging_on):
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._dir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self.name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._call("instantiate", self._fmu.instantiate, callbacks=self._callbacks,
                   loggingOn=logging_on)

    # --- logging and errors --------------------------------------------------------------------
    def _on_log(self, env, instance, status, category, message):
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        self.log.append(f"[{_STATUS.get(status, status)}] {text}")

    def _call(self, what, func, *args, **kwargs):
        try:
            return func(*args, **kwargs)
        except FMICallException as exc:
            self._failed(what, getattr(exc, "status", None), "status 2" in str(exc))
        except OSError as exc:
            raise FmuError(self.name, what, self.time, str(exc), list(self.log)) from None

    def _failed(self, what, code, discard=False):
        """Raise the typed exception of FMI status ``code`` returned by ``what``."""
        status = "discard" if discard or code == 2 else _STATUS.get(code, "error")
        kind = FmuDiscard if status == "discard" else FmuError
        if status in ("error", "fatal"):
            self.state = status
        raise kind(self.name, what, self.time, status, list(self.log)) from None

    def _direct(self, function):
        """``call(*args)`` of the FMI function ``function`` (e.g. "fmi2GetReal") on the per-step
        path: FMPy's ctypes function itself (its argument types set by FMPy) with FMPy's status
        check (a status above warning raises, here as :meth:`_call` does), without FMPy's two
        Python layers and ours around it (about 2-4 us a call). When FMPy logs its calls
        (fmiCallLogger) or keeps its functions otherwise, FMPy's method is called as before."""
        fmu = self._fmu
        functions = getattr(fmu, "_functions", None)
        if fmu.fmiCallLogger is not None or not isinstance(functions, dict) \
                or function not in functions:
            method, call = getattr(fmu, function), self._call
            return lambda *args: call(function, method, *args)
        c_function, failed = functions[function], self._failed

        def direct(*args):
            try:
                status = c_function(*args)
            except OSError as exc:
                raise FmuError(self.name, function, self.time, str(exc), list(self.log)) from None
            if status > 1:
                failed(function, status)
            return status
        return direct

    # --- variables -----------------------------------------------------------------------------
    def refs(self, names):
        """Value references of ``names``; unknown names raise KeyError naming the instance."""
        try:
            return [self.variables[n].valueReference for n in names]
        except KeyError as exc:
            raise KeyError(f"instance '{self.name}' has no variable {exc.args[0]!r}") from None

    def set(self, values):
        """Set variables from a ``{name: value}`` dict (Real, Integer, Boolean or String)."""
        groups = {}
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise KeyError(f"instance '{self.name}' has no variable {name!r}")
            groups.setdefault(var.type, ([], []))
            groups[var.type][0].append(var.valueReference)
            groups[var.type][1].append(value)
        for kind, (vrs, vals) in groups.items():
            if kind == "Real":
                self._call("fmi2SetReal", self._fmu.setReal, vrs, [float(v) for v in vals])
            elif kind in ("Integer", "Enumeration"):
                self._call("fmi2SetInteger", self._fmu.setInteger, vrs, [int(v) for v in vals])
            elif kind == "Boolean":
                self._call("fmi2SetBoolean", self._fmu.setBoolean, vrs, [bool(v) for v in vals])
            else:
                self._call("fmi2SetString", self._fmu.setString, vrs,
                           [str(v) for v in vals])

    def set_real(self, refs, values):
        self._call("fmi2SetReal", self._fmu.setReal, refs, values)

    def get_real(self, refs):
        return self._call("fmi2GetReal", self._fmu.getReal, refs)

    def get(self, names):
        """Values of Real variables ``names`` as a list of floats."""
        return self.get_real(self.refs(names))

    def _arrays(self, names):
        refs = self.refs(names)
        return (c_uint * len(refs))(*refs), (c_double * len(refs))(), len(refs)

    def reader(self, names):
        """A function returning the current values of the Real variables ``names`` as a ctypes
        array (indexable, sliceable), preallocated once: the fast path of the master."""
        vrs, values, n = self._arrays(names)
        get, component = self._direct("fmi2GetReal"), self._fmu.component

        def read():
            get(component, vrs, n, values)
            return values
        return read

    def writer(self, names):
        """A function setting the Real variables ``names`` from a sequence of floats (fast path)."""
        vrs, values, n = self._arrays(names)
        put, component = self._direct("fmi2SetReal"), self._fmu.component

        def write(new_values):
            values[:] = new_values
            put(component, vrs, n, values)
        return write

    # --- state ---------------------------------------------------------------------------------
    #: role -> (the FMI function, for error messages; FMPy's method), for the calls whose
    #: arguments are the same in FMI 2.0 and 3.0
    CALLS = {"get_state": ("fmi2GetFMUstate", "getFMUstate"),
             "set_state": ("fmi2SetFMUstate", "setFMUstate"),
             "serialize_state": ("fmi2SerializeFMUstate", "serializeFMUstate"),
             "deserialize_state": ("fmi2DeSerializeFMUstate", "deSerializeFMUstate"),
             "free_state": ("fmi2FreeFMUstate", "freeFMUstate"),
             "exit_initialization": ("fmi2ExitInitializationMode", "exitInitializationMode"),
             "step": ("fmi2DoStep", "doStep")}

    def _role(self, role, *args, **kwargs):
        name, method = self.CALLS[role]
        return self._call(name, getattr(self._fmu, method), *args, **kwargs)

    def get_state(self):
        """An opaque FMU state (fmi2GetFMUstate / fmi3GetFMUState)."""
        return self._role("get_state")

    def set_state(self, state):
        self._role("set_state", state)

    def serialize_state(self, state):
        """bytes of a state (fmi2SerializeFMUstate / fmi3SerializeFMUState)."""
        return bytes(self._role("serialize_state", state))

    def deserialize_state(self, blob):
        return self._role("deserialize_state", blob)

    def free_state(self, state):
        self._role("free_state", state)

    # --- life cycle ----------------------------------------------------------------------------
    def _enter_initialization(self, start_time, stop_time):
        self._call("fmi2SetupExperiment", self._fmu.setupExperiment, startTime=start_time,
                   stopTime=stop_time)
        self._call("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)

    def initialize(self, start_time=0.0, stop_time=None, enter_only=False):
        self.time = start_time
        self._enter_initialization(start_time, stop_time)
        self.state = "initializing"
        if not enter_only:
            self.exit_initialization()

    def exit_initialization(self):
        self._role("exit_initialization")
        self.state = "running"

    def step(self, time, step_size):
        self.time = time
        if self._do_step is None:
            self._do_step = self._direct("fmi2DoStep")
        self._do_step(self._fmu.component, time, step_size, 1)   # noSetFMUStatePrior...: true
        self.time = time + step_size

    def close(self):
        """Terminate (when running) and free the instance, then remove its folder. Idempotent.

        An instance that reported fatal is left alone: the FMI standard allows no further call
        (pythonfmu's freeInstance then crashes the process), so its memory is not reclaimed.
        """
        fmu, self._fmu = self._fmu, None
        if fmu is not None and self.state != "fatal":
            if self.state == "running":
                try:
                    fmu.terminate()
                except Exception:
                    pass
            try:
                # FMPy's freeInstance, with the bridge released between its two parts
                getattr(fmu, f"fmi{self.FMI_VERSION}FreeInstance")(fmu.component)
                release_bridge(fmu.dll)
                fmu.freeLibrary()
            except Exception:
                pass
        elif fmu is not None:
            release_bridge(fmu.dll)
        self.state = "closed"
        if self._dir:
            # pythonfmu put this FMU's resources first on sys.path; a copy of pythonfmu lies there
            resources = os.path.join(self._dir, "resources")
            sys.path[:] = [p for p in sys.path if os.path.normpath(p) != os.path.normpath(resources)]
            if self._owned and os.path.isdir(self._dir):
                shutil.rmtree(self._dir, ignore_errors=True)
        self._dir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def open_instance(path, name, logging_on=True):
    """An :class:`FmuInstance` (FMI 2.0) or :class:`~cosim.runtime.fmi3.Fmu3Instance` (FMI 3.0)
    of the FMU at ``path``, whichever its modelDescription.xml declares (read once)."""
    if not Path(path).is_file():
        return FmuInstance(path, name, logging_on=logging_on)      # its error names the path
    md = describe(path, name)
    if md.fmiVersion.startswith("3."):
        from .fmi3 import Fmu3Instance
        return Fmu3Instance(path, name, logging_on=logging_on, model_description=md)
    return FmuInstance(path, name, logging_on=logging_on, model_description=md)


__all__ = ["FmuInstance", "FmuError", "FmuDiscard", "UnsafeArchiveError", "open_instance",
           "release_bridge", "safe_extract"]
