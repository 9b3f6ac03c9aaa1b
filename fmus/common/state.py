"""Snapshots of a core's mutable state, for FMU state save/restore (fmi2GetFMUstate & co).

A core lists the attributes that change while it runs in ``STATE``; :class:`Stateful` copies them
out (numpy Generators as their bit-generator state) and back in. Parameters, maps and other
read-only parts are rebuilt from the parameters, not copied.
"""

import copy
import io
import pickle

import numpy as np


def _out(value):
    if isinstance(value, np.random.Generator):
        return ("numpy.Generator", type(value.bit_generator).__name__,
                copy.deepcopy(value.bit_generator.state))
    return copy.deepcopy(value)


def _in(value):
    if isinstance(value, tuple) and len(value) == 3 and value[0] == "numpy.Generator":
        bit_generator = getattr(np.random, value[1])()
        bit_generator.state = copy.deepcopy(value[2])
        return np.random.Generator(bit_generator)
    return copy.deepcopy(value)


class Stateful:
    """Mixin: ``snapshot()`` -> dict of copies of the attributes named in ``STATE``; ``restore``."""

    STATE = ()

    def snapshot(self):
        return {name: _out(getattr(self, name)) for name in self.STATE}

    def restore(self, data):
        missing = set(self.STATE) - set(data)
        if missing:
            raise ValueError(f"state lacks {sorted(missing)}")
        for name in self.STATE:
            setattr(self, name, _in(data[name]))


_ALLOWED = {("builtins", n) for n in ("dict", "list", "tuple", "set", "frozenset", "str", "bytes",
                                     "int", "float", "bool", "complex", "NoneType")}
_ALLOWED |= {("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "_reconstruct"),
             ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
             ("numpy._core.multiarray", "scalar"), ("copyreg", "_reconstructor"),
             ("builtins", "object"), ("numpy._core.numeric", "_frombuffer"),
             ("numpy.core.numeric", "_frombuffer")}


#: this package's top-level name: ``fmus``, or the private name it has inside an FMU
_PACKAGE = __name__.split(".")[0]


class _Restricted(pickle.Unpickler):
    """Only plain data, numpy arrays and this package's own classes; anything else in a state
    blob is refused."""

    def find_class(self, module, name):
        if (module, name) in _ALLOWED or module.split(".")[0] == _PACKAGE:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"an FMU state may not hold {module}.{name}")


def dumps(state):
    return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)


def loads(blob):
    return _Restricted(io.BytesIO(bytes(blob))).load()
