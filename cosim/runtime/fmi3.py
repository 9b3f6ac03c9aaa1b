"""FMI 3.0 instances for the master: an FMU's array variables seen as their elements.

The master, the scenario files and the MCAP log name vector elements ``r_BN_N[1]``, ... and matrix
elements ``I_B[1,1]``, ... (the FMI 2.0 FMUs' scalars); an FMI 3.0 FMU has one array variable
``r_BN_N`` with its dimensions. :class:`Fmu3Instance` presents each array as its elements
(row-major, the order FMI 3.0 serialises arrays in) and moves whole arrays through
fmi3GetFloat64 / fmi3SetFloat64, so that one master, one scenario file and one log layout serve
both versions. Everything else (extraction, logs, typed errors, clean-up) is
:class:`~cosim.runtime.fmi.FmuInstance`'s.
"""

from ctypes import c_double, c_uint
from dataclasses import dataclass
from types import SimpleNamespace

from fmpy.fmi3 import FMU3Slave

from .fmi import FmuInstance

#: FMI 3.0 variable types -> the FMI 2.0 type names the master checks values against (Float64
#: alone is "Real": the master connects and logs only those; a Float32 keeps its own name)
_TYPES = {"Float64": "Real", "Float32": "Float32", "Int32": "Integer", "Int64": "Integer",
          "Int16": "Integer", "Int8": "Integer", "UInt32": "Integer", "UInt16": "Integer",
          "UInt8": "Integer", "UInt64": "Integer", "Boolean": "Boolean", "String": "String",
          "Enumeration": "Enumeration"}


class ArrayError(ValueError):
    """An FMI 3.0 variable the master cannot present (an array whose size is a structural
    parameter, or an array of a type other than Float64)."""


@dataclass
class Element:
    """One element of an FMI 3.0 variable (a scalar is its own only element)."""
    name: str                   # 'r_BN_N[2]', 'I_B[1,3]' or the scalar's name
    type: str                   # FMI 2 type name: Real, Integer, Boolean, String, Enumeration
    causality: str
    variability: str
    description: str
    unit: str
    start: str
    valueReference: int         # the array variable's
    offset: int                 # index into the array's values (0 for a scalar)
    fmi3_type: str = "Float64"  # the FMI 3.0 type (Float64, Int32, Boolean, ...)
    declaredType: object = None


def _element_names(name, shape):
    if len(shape) == 1:
        return [f"{name}[{i + 1}]" for i in range(shape[0])]
    if len(shape) == 2:
        return [f"{name}[{i + 1},{j + 1}]" for i in range(shape[0]) for j in range(shape[1])]
    raise ArrayError(f"{name}: arrays of {len(shape)} dimensions are not supported")


def element_view(md):
    """A model description whose ``modelVariables`` are the :class:`Element` s of ``md``'s."""
    elements = []
    for v in md.modelVariables:
        kind = _TYPES.get(v.type, v.type)
        starts = str(v.start).split() if v.start is not None else []
        if not v.dimensions:
            elements.append(Element(v.name, kind, v.causality, v.variability, v.description or "",
                                    v.unit or "", v.start, v.valueReference, 0, v.type))
            continue
        if any(d.start is None for d in v.dimensions):
            raise ArrayError(f"{md.modelName}.{v.name}: its size is set by a structural "
                             "parameter, which the albedo-cosim master does not support")
        if v.type != "Float64":
            raise ArrayError(f"{md.modelName}.{v.name}: arrays of {v.type} are not supported")
        shape = [int(d.start) for d in v.dimensions]
        for offset, name in enumerate(_element_names(v.name, shape)):
            elements.append(Element(
                name, kind, v.causality, v.variability,
                f"{v.description or ''}, element {name[len(v.name):]}", v.unit or "",
                starts[offset] if offset < len(starts) else None, v.valueReference, offset))
    return SimpleNamespace(modelName=md.modelName, guid=md.guid, fmiVersion=md.fmiVersion,
                           coSimulation=md.coSimulation, modelVariables=elements)


class Fmu3Instance(FmuInstance):
    """One FMI 3.0 co-simulation instance, with :class:`FmuInstance`'s interface over elements."""

    FMI_VERSION = 3

    def _view(self, md):
        super()._view(md)
        view = element_view(md)
        # the current values of every Float64 array, set as a whole (its start values at first)
        self._arrays = {}
        for e in view.modelVariables:
            if e.type == "Real":
                self._arrays.setdefault(e.valueReference, []).append(
                    float(e.start) if e.start not in (None, "") else 0.0)
        return view

    def _instantiate(self, md, logging_on):
        self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._dir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self.name)
        self._call("fmi3InstantiateCoSimulation", self._fmu.instantiate, loggingOn=logging_on,
                   logMessage=self._on_log3)

    def _on_log3(self, environment, status, category, message):
        self._on_log(environment, None, status, category, message)

    # --- variables -----------------------------------------------------------------------------
    def _element(self, name):
        var = self.variables.get(name)
        if var is None:
            raise KeyError(f"instance '{self.name}' has no variable {name!r}")
        return var

    def set(self, values):
        """Set variables from a ``{element name: value}`` dict; an array is set as a whole."""
        floats, others = [], {}
        for name, value in values.items():
            var = self._element(name)
            if var.type == "Real":
                self._arrays[var.valueReference][var.offset] = float(value)
                if var.valueReference not in floats:
                    floats.append(var.valueReference)
            else:
                # scalars of the other types, each through FMPy's setter of its own type
                kind = "Int64" if var.fmi3_type == "Enumeration" else var.fmi3_type
                others.setdefault(kind, ([], []))
                others[kind][0].append(var.valueReference)
                others[kind][1].append(value)
        if floats:
            self._set_float64(floats)
        casts = {"Boolean": bool, "String": str, "Float32": float}
        for kind, (vrs, vals) in others.items():
            cast = casts.get(kind, int)
            self._call(f"fmi3Set{kind}", getattr(self._fmu, f"set{kind}"), vrs,
                       [cast(v) for v in vals])

    def _set_float64(self, vrs):
        values = [v for vr in vrs for v in self._arrays[vr]]
        self._call("fmi3SetFloat64", self._fmu.setFloat64, vrs, values)

    def _plan(self, names):
        """(array value references, their total size, the index of each name's value)."""
        vrs, starts, total = [], {}, 0
        for name in names:
            var = self._element(name)
            if var.type != "Real":
                raise KeyError(f"instance '{self.name}': {name} is not a Float64 variable")
            if var.valueReference not in starts:
                vrs.append(var.valueReference)
                starts[var.valueReference] = total
                total += len(self._arrays[var.valueReference])
        picks = [starts[self.variables[n].valueReference] + self.variables[n].offset
                 for n in names]
        return vrs, total, picks

    def get(self, names):
        """Values of Float64 elements ``names`` as a list of floats."""
        vrs, total, picks = self._plan(names)
        values = self._call("fmi3GetFloat64", self._fmu.getFloat64, vrs, total)
        return [values[i] for i in picks]

    def reader(self, names):
        """A function returning the current values of the elements ``names`` (the fast path: one
        fmi3GetFloat64 call into a preallocated array; no copy when ``names`` are whole arrays in
        order, as an FMU's outputs are)."""
        vrs, total, picks = self._plan(names)
        c_vrs, values = (c_uint * len(vrs))(*vrs), (c_double * total)()
        fmu, call = self._fmu, self._call
        whole = picks == list(range(total))

        def read():
            call("fmi3GetFloat64", fmu.fmi3GetFloat64, fmu.component, c_vrs, len(vrs), values,
                 total)
            return values if whole else [values[i] for i in picks]
        return read

    def writer(self, names):
        """A function setting the elements ``names`` from a sequence of floats; the arrays they
        belong to are sent whole, elements not named keeping their last values (without a copy
        when ``names`` are whole arrays in order, as connected vectors are)."""
        vrs, total, picks = self._plan(names)
        c_vrs, values = (c_uint * len(vrs))(*vrs), (c_double * total)()
        fmu, call = self._fmu, self._call
        if picks == list(range(total)):
            # each array's span in new_values: its last values are kept for set()
            spans, start = [], 0
            for vr in vrs:
                array = self._arrays[vr]
                spans.append((array, start, start + len(array)))
                start += len(array)

            def write(new_values):
                values[:] = new_values
                call("fmi3SetFloat64", fmu.fmi3SetFloat64, fmu.component, c_vrs, len(vrs),
                     values, total)
                for array, first, end in spans:
                    array[:] = new_values[first:end]
            return write
        targets = [(self._arrays[self.variables[n].valueReference], self.variables[n].offset)
                   for n in names]
        arrays = [self._arrays[vr] for vr in vrs]

        def write(new_values):
            for (array, offset), value in zip(targets, new_values):
                array[offset] = value
            values[:] = [v for array in arrays for v in array]
            call("fmi3SetFloat64", fmu.fmi3SetFloat64, fmu.component, c_vrs, len(vrs), values,
                 total)
        return write

    # --- state and life cycle ------------------------------------------------------------------
    def step(self, time, step_size):
        self.time = time
        self._role("step", currentCommunicationPoint=time, communicationStepSize=step_size)
        self.time = time + step_size

    CALLS = {"get_state": ("fmi3GetFMUState", "getFMUState"),
             "set_state": ("fmi3SetFMUState", "setFMUState"),
             "serialize_state": ("fmi3SerializeFMUState", "serializeFMUState"),
             "deserialize_state": ("fmi3DeserializeFMUState", "deserializeFMUState"),
             "free_state": ("fmi3FreeFMUState", "freeFMUState"),
             "exit_initialization": ("fmi3ExitInitializationMode", "exitInitializationMode"),
             "step": ("fmi3DoStep", "doStep")}

    def _enter_initialization(self, start_time, stop_time):
        self._call("fmi3EnterInitializationMode", self._fmu.enterInitializationMode,
                   startTime=start_time, stopTime=stop_time)


__all__ = ["ArrayError", "Element", "Fmu3Instance", "element_view"]
