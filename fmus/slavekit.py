"""FMI plumbing shared by the slave modules (the counterpart of the Reference-FMUs' ``src/``).

A slave class derives from :class:`CoreSlave`, declares its variables with the ``add_*`` methods in
``__init__`` and implements ``make_core``, ``initial_outputs`` and ``step_outputs``. The base class
keeps parameters, inputs and outputs in plain dicts of lists, maps FMI value references to them,
builds the core when initialisation ends (after the importer has set the parameters) and turns
core exceptions into FMI errors whose message reaches the importer's logger.

Every variable's description starts with its unit in brackets, e.g. ``[m] spacecraft position in
N, x``; the build writes the ``unit`` attributes and UnitDefinitions from it
(:data:`fmus.common.units.UNITS`).
"""

import copy
import importlib
import os
import pkgutil
import sys
import traceback

import fmus as _package           # the private name inside an FMU (cosim/runtime/build.py)
from fmus import __version__
from fmus._fmi import FMI_VERSION
from fmus.common.state import dumps, loads

if FMI_VERSION == 3:
    from fmus.slavekit3 import Declarations, SlaveBase, Status
else:
    from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave as SlaveBase, Fmi2Variability, \
        Integer, Real, String
    from pythonfmu.enums import Fmi2Status as Status


_everything_imported = False


def _import_everything():
    """Import every module of the package now. Inside an FMU the package is loaded from the
    extracted resources of the first instance of this build (any of its five FMUs); a host that
    frees that instance removes the folder, while later instances reuse the imported modules.
    Everything imported here is in memory then; an import first made later would look for files
    that are gone. (The FMI 3 plumbing is imported only by an FMI 3 build, which has pythonfmu3.)"""
    global _everything_imported
    if _everything_imported:
        return
    skip = {f"{_package.__name__}.slavekit3"} if FMI_VERSION != 3 else set()
    for info in pkgutil.walk_packages(_package.__path__, _package.__name__ + "."):
        if info.name not in skip:
            importlib.import_module(info.name)
    _everything_imported = True


_AXES = ("x", "y", "z", "w")


def element_label(description, size, i, axes=True):
    """The description of element ``i`` (0-based) of a vector of ``size``: ', x' .. ', w' for the
    axes of a vector of up to 4, ', element i' otherwise (FMI 2 names every element)."""
    if size == 1:
        return description
    if axes and size <= 4:
        return f"{description}, {_AXES[i]}"
    return f"{description}, element {i + 1}"


if FMI_VERSION != 3:
    class Declarations:
        """FMI 2.0 variables: a vector ``name`` of n is n Reals ``name[1]`` .. ``name[n]``."""

        @staticmethod
        def _names(name, size, shape=None):
            if shape is not None:                 # a matrix, row-major: name[i,j]
                return [f"{name}[{i + 1},{j + 1}]" for i in range(shape[0])
                        for j in range(shape[1])]
            if size == 1:
                return [name]
            return [f"{name}[{i + 1}]" for i in range(size)]

        def _register_real(self, variable, values, i, settable):
            """Register a Real held in ``values[i]`` and enter it in the tables of
            :meth:`get_real` / :meth:`set_real`."""
            self.register_variable(variable)
            self._real_cells[variable.value_reference] = (values, i)
            if settable:
                self._real_inputs[variable.value_reference] = (values, i)

        def add_output(self, name, size, unit, description, axes=True, shape=None):
            """Outputs ``name`` (size 1) or ``name[1..size]`` [unit] (with ``shape`` (n, m) a
            matrix ``name[i,j]`` of n m values, row-major), read from ``self.outputs[name]`` (a
            list that :meth:`publish` fills in place)."""
            size = size if shape is None else shape[0] * shape[1]
            self.outputs[name] = values = [0.0] * size
            for i, full in enumerate(self._names(name, size, shape)):
                self._register_real(Real(
                    full, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                    description=f"[{unit}] {element_label(description, size, i, axes)}",
                    getter=(lambda i=i: values[i])), values, i, False)

        def add_input(self, name, size, unit, description, start=0.0, axes=True, shape=None):
            """Continuous Real inputs ``name[1..size]`` [unit] (with ``shape`` (n, m) a matrix
            ``name[i,j]``, row-major) into ``self.inputs[name]``."""
            size = size if shape is None else shape[0] * shape[1]
            starts = list(start) if isinstance(start, (list, tuple)) else [start] * size
            self.inputs[name] = values = [float(v) for v in starts]
            for i, full in enumerate(self._names(name, size, shape)):
                self._register_real(Real(
                    full, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                    description=f"[{unit}] {element_label(description, size, i, axes)}",
                    getter=(lambda i=i: values[i]),
                    setter=(lambda v, i=i: values.__setitem__(i, float(v)))), values, i, True)

        def _add_array_param(self, name, shape, unit, description):
            data = self.params[name]
            if len(shape) == 1:
                cells = [((i,), f"{name}[{i + 1}]") for i in range(shape[0])]
            else:
                cells = [((i, j), f"{name}[{i + 1},{j + 1}]")
                         for i in range(shape[0]) for j in range(shape[1])]
            for index, full in cells:
                if len(index) == 1:
                    getter = (lambda i=index[0]: data[i])
                    setter = (lambda v, i=index[0]: data.__setitem__(i, float(v)))
                    values, i = data, index[0]
                else:
                    getter = (lambda i=index[0], j=index[1]: data[i][j])
                    setter = (lambda v, i=index[0], j=index[1]: data[i].__setitem__(j, float(v)))
                    values, i = data[index[0]], index[1]
                self._register_real(Real(
                    full, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                    description=f"[{unit}] {description}, element {full[len(name):]}",
                    getter=getter, setter=setter), values, i, True)

        def _add_scalar_param(self, name, kind, text):
            params = self.params
            variable = {bool: Boolean, int: Integer, str: String, float: Real}[kind]
            self.register_variable(variable(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=text, getter=(lambda: params[name]),
                setter=(lambda v: params.__setitem__(name, kind(v)))))

        # fmi2GetReal / fmi2SetReal without a Python call per value: pythonfmu's loop calls one
        # getter or setter lambda per value reference; the Reals held in lists (inputs, outputs,
        # array parameters) are read and written through a table value reference -> (list,
        # index) instead. A call naming any other value reference (a scalar parameter, a wrong
        # type, an unknown one) is left to pythonfmu whole, with its conversions and errors.
        def get_real(self, vrs):
            cells = self._real_cells
            try:
                return [float(values[i]) for values, i in map(cells.__getitem__, vrs)]
            except KeyError:
                return super().get_real(vrs)

        def set_real(self, vrs, values):
            cells = self._real_inputs
            try:
                targets = [cells[vr] for vr in vrs]
            except KeyError:
                return super().set_real(vrs, values)
            for (store, i), value in zip(targets, values):
                store[i] = float(value)


def _declare_range(var, minimum, maximum):
    """Write ``min`` / ``max`` into the variable's XML (FMI 2: its Real / Integer element; FMI 3:
    the variable's own element), which pythonfmu's variables do not declare themselves."""
    to_xml = var.to_xml

    def with_range():
        node = to_xml()
        typed = next((child for child in node if child.tag in ("Real", "Integer")), node)
        for key, value in (("min", minimum), ("max", maximum)):
            if value is not None:
                typed.set(key, repr(float(value)) if isinstance(value, float) else str(value))
        return node
    var.to_xml = with_range


class CoreSlave(Declarations, SlaveBase):
    """Base of the albedo-cosim slaves: variable declaration helpers, core life cycle, errors.

    The same class body serves FMI 2.0 (pythonfmu) and FMI 3.0 (pythonfmu3): a build for FMI 3
    writes ``FMI_VERSION = 3`` into its private copy of the package, and only the declarations
    (scalars or arrays) and the base class differ."""

    author = "albedo-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _import_everything()      # at the first instance: every import complete, its folder there
        self.params = {}
        self.inputs = {}
        self.outputs = {}
        self._real_cells = {}      # FMI 2: value reference -> (list, index) of each list-held Real
        self._real_inputs = {}     # the settable ones among them
        self.core = None
        self.start_time = self.time = 0.0         # time: the communication point reached [s]
        self.stop_time = None

    def add_param(self, name, start, unit="", description="", shape=None, minimum=None,
                  maximum=None, choices=None):
        """A fixed parameter: Real (float start), Integer (int), Boolean (bool) or String (str).

        ``shape`` (n,) or (n, m) declares a Real vector or matrix (FMI 2: ``name[i]`` or
        ``name[i,j]``; FMI 3: one array) whose start is a nested sequence; ``self.params[name]``
        then holds a list (of lists). ``minimum`` / ``maximum`` (Real, Integer) become the
        variable's ``min`` / ``max`` in modelDescription.xml; ``choices`` (String) end its
        description as ``(one of: a | b | c)``. Importers (and the albedo-cosim master, before it
        instantiates anything) can check a value against them; the core checks it again.
        """
        first = len(self.vars)
        if shape is not None:
            self.params[name] = [list(map(float, row)) for row in start] if len(shape) == 2 \
                else [float(v) for v in start]
            self._add_array_param(name, shape, unit, description)
        else:
            # bool before int: a bool is an int to isinstance
            kind = next((t for t in (bool, int, str) if isinstance(start, t)), float)
            self.params[name] = kind(start)
            text = f"[{unit}] {description}" if kind is float else description
            if choices:
                text = f"{text} (one of: {' | '.join(choices)})"
            self._add_scalar_param(name, kind, text)
        if minimum is not None or maximum is not None:
            for var in list(self.vars.values())[first:]:
                _declare_range(var, minimum, maximum)

    # --- life cycle ----------------------------------------------------------------------------
    def make_core(self):
        """Build and return the core from ``self.params`` (raise ConfigError on bad values)."""
        raise NotImplementedError

    def initial_outputs(self):
        """Compute ``self.outputs`` at the start time (the core exists)."""
        raise NotImplementedError

    def step_outputs(self, t_end, step_size):
        """Advance the core to ``t_end`` [s after start] and update ``self.outputs``."""
        raise NotImplementedError

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = self.time = float(start_time or 0.0)
        self.stop_time = None if stop_time is None else float(stop_time)

    def _fail(self, where, exc):
        """Log an error: to the importer's logger, and on stderr too unless the importer said it
        listens (``ALBEDO_COSIM_FMU_STDERR=0``, which the albedo-cosim master sets): pythonfmu
        passes log messages on only when the importer instantiated with logging on, and FMPy's
        default is off, which left a refused parameter as a bare 'status 4 (fatal)'."""
        message = f"{self.modelName} '{self.instance_name}' {where}: {exc}"
        if not isinstance(exc, (ValueError, RuntimeError)):
            message += "\n" + traceback.format_exc()
        self.log(message, Status.error)
        if os.environ.get("ALBEDO_COSIM_FMU_STDERR", "1") != "0":
            print(f"[error] {message}", file=sys.stderr, flush=True)
        return message

    def exit_initialization_mode(self):
        try:
            self.core = self.make_core()
            self.initial_outputs()
        except Exception as exc:
            raise RuntimeError(self._fail("at initialisation", exc)) from exc

    def do_step(self, current_time, step_size):
        if self.core is None:
            self.log("do_step called before initialisation ended", Status.error)
            return False
        t_end = (current_time - self.start_time) + step_size
        try:
            self.step_outputs(t_end, step_size)
        except Exception as exc:
            self._fail(f"in the step from t={current_time} s to t={current_time + step_size} s",
                       exc)
            return False
        self.time = current_time + step_size
        return True

    # --- state save / restore (fmi2GetFMUstate, fmi2SerializeFMUstate, ...) -----------------------
    def _get_fmu_state(self):
        """Everything a restored instance needs to replay: parameters, inputs, outputs, times and
        the core's mutable state (its random generator included), as plain data."""
        return {"albedo_cosim_state": 1, "model": self.modelName, "version": __version__,
                "params": copy.deepcopy(self.params), "inputs": copy.deepcopy(self.inputs),
                "outputs": copy.deepcopy(self.outputs), "start_time": self.start_time, "time": self.time,
                "stop_time": self.stop_time,
                "core": None if self.core is None else self.core.snapshot()}

    def _set_fmu_state(self, state):
        if not isinstance(state, dict) or state.get("albedo_cosim_state") != 1:
            raise ValueError(f"{self.modelName} '{self.instance_name}': this FMU state was not "
                             "saved by an albedo-cosim FMU; refusing to restore it")
        if state["model"] != self.modelName or state["version"] != __version__:
            raise ValueError(f"{self.modelName} '{self.instance_name}': the FMU state comes from "
                             f"{state['model']} {state['version']}, not {self.modelName} "
                             f"{__version__}; refusing to restore it")
        if set(state["inputs"]) != set(self.inputs) or set(state["outputs"]) != set(self.outputs):
            raise ValueError(f"{self.modelName} '{self.instance_name}': the FMU state has other "
                             "variables (another build of the FMU); refusing to restore it")
        # in place: the FMI getters and setters hold these very lists and dicts
        for name, value in state["params"].items():
            if isinstance(value, list):
                if value and isinstance(value[0], list):
                    for row, saved in zip(self.params[name], value):
                        row[:] = saved
                else:
                    self.params[name][:] = value
            else:
                self.params[name] = value
        for name, value in state["inputs"].items():
            self.inputs[name][:] = value
        for name, value in state["outputs"].items():
            self.outputs[name][:] = value
        self.start_time, self.stop_time = state["start_time"], state["stop_time"]
        self.time = state["time"]
        if state["core"] is None:
            self.core = None
        else:
            self.core = self.make_core()
            self.core.restore(state["core"])

    @staticmethod
    def _fmu_state_to_bytes(state):
        return dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(blob):
        return loads(blob)

    # helper for subclasses: copy a core's name -> list dict into the outputs, in place (the FMI
    # getters hold these lists)
    def publish(self, values):
        out = self.outputs
        for name, vals in values.items():
            target = out.get(name)
            if target is not None:
                if getattr(vals, "ndim", 1) > 1:           # a matrix output, row-major
                    vals = vals.reshape(-1)
                if len(vals) != len(target):
                    raise ValueError(f"{self.modelName} '{self.instance_name}': the core gave "
                                     f"{len(vals)} values for {name}, which has {len(target)}")
                target[:] = vals
