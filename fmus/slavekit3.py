"""FMI 3.0 declarations of :class:`fmus.slavekit.CoreSlave` (pythonfmu3), imported only by the
private copy of the package inside an FMI 3.0 FMU.

A vector or matrix is one Float64 array variable with its dimensions (``I`` of 24, ``I_B`` of
3 x 3) where FMI 2.0 has one scalar per element; names, units, starts and defaults are the same.
A set of an array with the wrong number of values is refused with both lengths.
"""

from pythonfmu3 import Boolean, Dimension, Fmi3Causality, Fmi3Slave as SlaveBase, \
    Fmi3Variability, Float64, Int32, String
from pythonfmu3.enums import Fmi3Status as Status


class ArrayLengthError(ValueError):
    """An array variable was set with a number of values other than its size."""


def _dimensions(shape):
    return [Dimension(start=str(n)) for n in shape]


class Declarations:
    """FMI 3.0 variables: a vector ``name`` of n is one Float64 array ``name`` of dimension n;
    and ``time``, the independent variable FMI 3.0 requires (the communication time [s])."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self._float64_sizes = {}                 # value reference -> number of values
        self.register_variable(Float64(
            "time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous,
            description="[s] simulation time", unit="s", getter=lambda: self.time))

    def _array_setter(self, name, size, store):
        """A setter writing ``size`` values into ``store`` (a list, in place), or refusing."""
        def setter(values):
            values = list(values)
            if len(values) != size:
                raise ArrayLengthError(f"{self.modelName} '{self.instance_name}': {name} has "
                                       f"{size} elements, {len(values)} values were given")
            store[:] = map(float, values)
        return setter

    def set_float64(self, vrs, values):
        """fmi3SetFloat64: the values must fill the variables exactly (pythonfmu3's own would
        slice whatever it was given); sizes are looked up once per variable."""
        sizes = self._float64_sizes
        for vr in vrs:
            if vr not in sizes:
                var = self.vars[vr]
                if not isinstance(var, Float64):
                    raise TypeError(f"{self.modelName} '{self.instance_name}': value reference "
                                    f"{vr} ({var.name}) is not a Float64")
                sizes[vr] = var.size(self.vars)
        total = sum(sizes[vr] for vr in vrs)
        if len(values) != total:
            names = ", ".join(f"{self.vars[vr].name} ({sizes[vr]})" for vr in vrs)
            raise ArrayLengthError(f"{self.modelName} '{self.instance_name}': fmi3SetFloat64 of "
                                   f"{names} needs {total} values, {len(values)} were given")
        offset = 0
        for vr in vrs:
            n = sizes[vr]
            self.vars[vr].setter(values[offset] if n == 1 else values[offset:offset + n])
            offset += n

    def add_output(self, name, size, unit, description, axes=True, shape=None):
        """Output ``name`` [unit] (an array of ``size`` when size > 1, or of ``shape`` (n, m),
        row-major) of ``self.outputs[name]``."""
        size = size if shape is None else shape[0] * shape[1]
        self.outputs[name] = [0.0] * size
        store = self.outputs
        getter = (lambda: store[name][0]) if size == 1 else (lambda: list(store[name]))
        self.register_variable(Float64(
            name, causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
            description=f"[{unit}] {description}", unit=unit or None,
            dimensions=_dimensions(shape or (size,)) if size > 1 else [], getter=getter))

    def add_input(self, name, size, unit, description, start=0.0, axes=True, shape=None):
        """Continuous Float64 input ``name`` [unit] (an array when size > 1, or of ``shape``
        (n, m), row-major) into ``self.inputs[name]``."""
        size = size if shape is None else shape[0] * shape[1]
        starts = list(start) if isinstance(start, (list, tuple)) else [start] * size
        self.inputs[name] = values = [float(v) for v in starts]
        if size == 1:
            getter, setter = (lambda: values[0]), (lambda v: values.__setitem__(0, float(v)))
        else:
            getter, setter = (lambda: list(values)), self._array_setter(name, size, values)
        self.register_variable(Float64(
            name, causality=Fmi3Causality.input, variability=Fmi3Variability.continuous,
            description=f"[{unit}] {description}", unit=unit or None,
            dimensions=_dimensions(shape or (size,)) if size > 1 else [], getter=getter,
            setter=setter))

    def _add_array_param(self, name, shape, unit, description):
        data = self.params[name]
        if len(shape) == 1:
            getter, setter = (lambda: list(data)), self._array_setter(name, shape[0], data)
        else:
            flat = [v for row in data for v in row]
            write = self._array_setter(name, shape[0] * shape[1], flat)

            def getter():
                return [v for row in data for v in row]

            def setter(values):
                write(values)
                for i, row in enumerate(data):
                    row[:] = flat[i * shape[1]:(i + 1) * shape[1]]
        self.register_variable(Float64(
            name, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
            description=f"[{unit}] {description}", unit=unit or None,
            dimensions=_dimensions(shape), getter=getter, setter=setter))

    def _add_scalar_param(self, name, kind, text):
        params = self.params
        variable = {bool: Boolean, int: Int32, str: String, float: Float64}[kind]
        extra = {"unit": text[1:text.index("]")] or None} if kind is float else {}
        self.register_variable(variable(
            name, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
            description=text, getter=(lambda: params[name]),
            setter=(lambda v: params.__setitem__(name, kind(v))), **extra))


__all__ = ["ArrayLengthError", "Declarations", "SlaveBase", "Status"]
