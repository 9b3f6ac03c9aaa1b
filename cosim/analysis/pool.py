"""Where the runs of a table go: in this process, one after the other, or onto a Dask cluster.

A table function (``tables.table4``, ``table5``, ``miscal_table``, ``ar_miscal_table``) is split
in two: its runs, each one task (a top-level function of plain arguments that runs a scenario and
reduces its log to the numbers the table needs), submitted to a pool; and the function that makes
the table from their results, in the runs' order. With :class:`InProcess` (the default) a task runs
when its result is first asked for, so the table is computed as it always was; with
:class:`OnCluster` every task is a Dask future, and ``albedo-cosim reproduce`` submits all of its
tables' runs at once (longest first, by ``priority``) so that the workers stay busy while this
process only collects. The numbers are the same either way: the same task, with the same seed,
on the same log.
"""


class _Deferred:
    """A task of :class:`InProcess`: run once, when its result is first asked for."""

    def __init__(self, fn, args):
        self._fn, self._args = fn, args
        self._done, self._value, self._error = False, None, None

    def result(self):
        if not self._done:
            try:
                self._value = self._fn(*self._args)
            except Exception as exc:           # kept, and raised to every caller of result()
                self._error = exc
            self._done = True
            self._fn = self._args = None
        if self._error is not None:
            raise self._error
        return self._value

    def done(self):
        return self._done


class InProcess:
    """Every task run in this process, when its result is first asked for."""

    def submit(self, fn, *args, priority=0):
        return _Deferred(fn, args)

    def as_completed(self, handles):
        """The handles in their order, each run first (its error kept for its result())."""
        for handle in handles:
            try:
                handle.result()
            except Exception:
                pass
            yield handle


class OnCluster:
    """Every task a future on the Dask ``client``; higher ``priority`` runs first."""

    def __init__(self, client):
        self.client = client

    def submit(self, fn, *args, priority=0):
        return self.client.submit(fn, *args, priority=priority, pure=False)

    def as_completed(self, handles):
        from distributed import as_completed

        return as_completed(list(handles))


class Pending:
    """A table's runs, submitted, and the function that makes the table of their results
    (``finish(results)``, the results in the order of ``handles``)."""

    def __init__(self, handles, finish):
        self.handles, self._finish = list(handles), finish

    def result(self):
        return self._finish([h.result() for h in self.handles])


__all__ = ["InProcess", "OnCluster", "Pending"]
