"""Scenario fault tables: sensor dropouts and errors injected by the master, so that every
scenario can test how its estimators cope.

A scenario lists its faults as TOML array tables::

    [[faults]]
    signal = "truth.omega_meas_B"    # INSTANCE.OUTPUT: a whole vector, or one element "x[2]"
    start = 30.0                     # [s] first time the fault applies
    stop = 32.0                      # [s] first time it no longer applies (start <= t < stop)
    kind = "nan"                     # nan | stuck | offset
    value = 0.0                      # offset: added to the value (the output's unit); else unused

The master applies a fault to the output *as its readers receive it*: the source's own log keeps
the true value, and every input connected to that output gets the faulted one, when the value it
receives belongs to a time in [start, stop). The time of a value is the time its source has
reached: in the Gauss-Seidel order a source that steps before its reader hands over the new
sample (t = (k + 1) h at step k), a source after it (a delayed loop) the previous one (k h).
``nan`` replaces the value by NaN (a lost sample), ``stuck`` by the last value the reader received
before the window (the first in the window if it starts at 0), ``offset`` adds ``value``.
"""

import math
from dataclasses import dataclass


class FaultError(ValueError):
    """A fault names an output the wiring does not have (the validation layer,
    :mod:`cosim.runtime.validate`, refuses that first: a scenario that passed it never sees this)."""


@dataclass
class Fault:
    signal: str           # INSTANCE.OUTPUT as written
    instance: str
    output: str           # a vector's base name or one scalar variable
    start: float
    stop: float
    kind: str
    value: float = 0.0

    def describe(self):
        """A plain dict of the fault, for the log's metadata."""
        return {"signal": self.signal, "start": self.start, "stop": self.stop, "kind": self.kind,
                "value": self.value}


def parse_faults(tables):
    """[Fault] of a scenario's ``faults`` array, tables that :func:`cosim.runtime.validate.
    check_data` has checked (keys, types, 0 <= start < stop, kind, an offset's value)."""
    out = []
    for entry in tables:
        signal = entry["signal"].strip()
        instance, output = signal.split(".", 1)
        out.append(Fault(signal, instance, output, float(entry["start"]), float(entry["stop"]),
                         entry["kind"], float(entry.get("value", 0.0))))
    return out


class FaultPlan:
    """The faults of a run placed on the master's wiring: for every reader, the positions of its
    gathered input row that come from a faulted output. ``apply(reader, row, k)`` changes the row
    the master gathered for ``reader`` at step ``k`` (None: at initialisation, t = 0)."""

    def __init__(self, faults, outputs, feeds, order, step_size, jacobi=False):
        self.h = float(step_size)
        self.faults = faults
        self.places = {}              # reader -> [(fault, row position, source stepped before)]
        self.held = {}                # (reader, position) -> the last value received
        readers = {f.signal: [] for f in faults}
        for fault in faults:
            names = outputs.get(fault.instance)
            if names is None:
                raise FaultError(f"fault on {fault.signal}: the scenario has no instance "
                                 f"{fault.instance!r}")
            picks = {i for i, v in enumerate(names)
                     if v == fault.output or v.split("[")[0] == fault.output}
            if not picks:
                raise FaultError(f"fault on {fault.signal}: instance {fault.instance!r} has no "
                                 f"output {fault.output!r}")
            for reader, reader_feeds in feeds.items():
                position = 0
                for source, indices in reader_feeds:
                    for i in indices:
                        if source == fault.instance and i in picks:
                            before = not jacobi and order.index(source) < order.index(reader)
                            self.places.setdefault(reader, []).append((fault, position, before))
                            readers[fault.signal].append(reader)
                        position += 1
        self.readers = {signal: sorted(set(r)) for signal, r in readers.items()}

    def unread(self):
        """The faulted signals no input reads (the fault then changes nothing)."""
        return [signal for signal, readers in self.readers.items() if not readers]

    def apply(self, reader, row, k):
        """``row`` with the faults of ``reader`` applied for step ``k`` (in place; returned)."""
        places = self.places.get(reader)
        if not places:
            return row
        for fault, position, before in places:
            t = 0.0 if k is None else ((k + 1) * self.h if before else k * self.h)
            key = (reader, position)
            if not (fault.start <= t + 1e-9 * self.h and t < fault.stop - 1e-9 * self.h):
                self.held[key] = row[position]
                continue
            if fault.kind == "nan":
                row[position] = math.nan
            elif fault.kind == "offset":
                row[position] = row[position] + fault.value
            else:
                row[position] = self.held.setdefault(key, row[position])
        return row
