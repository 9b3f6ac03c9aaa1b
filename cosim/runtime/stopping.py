"""Stopping a command on a signal: Ctrl-C (SIGINT), SIGTERM (what ``timeout``, ``kill`` and batch
systems send) and SIGHUP (a closed terminal) all stop it the same way.

Outside a run the CLI turns SIGTERM and SIGHUP into :class:`Terminated` (a KeyboardInterrupt, as
Python makes of SIGINT), so that every ``finally`` and ``with`` runs and no temporary file is left.
During a run the master only sets a flag (:func:`stop_flag`), because an exception raised inside an
FMU's Python code would become an FMI fatal error; the run stops between two steps and finishes its
log. Exit status: 130 after SIGINT, 143 after SIGTERM or SIGHUP (see :func:`exit_status`).
"""

import contextlib
import signal

#: the signals that stop a command, with the exit status it then ends with
EXIT_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 143}

NAMES = {signal.SIGINT: "Ctrl-C (SIGINT)", signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP"}


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP outside a run; ``signum`` says which."""

    def __init__(self, signum):
        super().__init__(NAMES.get(signum, str(signum)))
        self.signum = signum


def exit_status(exc):
    """The exit status for a KeyboardInterrupt ``exc`` (130, or 143 for SIGTERM / SIGHUP)."""
    return EXIT_STATUS.get(getattr(exc, "signum", signal.SIGINT), 130)


def _install(handler, signums):
    """Install ``handler`` for ``signums``; returns {signum: previous} (empty off the main thread)."""
    previous = {}
    for signum in signums:
        try:
            previous[signum] = signal.signal(signum, handler)
        except ValueError:                  # not the main thread: signals stay as they are
            break
    return previous


def raise_on_termination():
    """From now on SIGTERM and SIGHUP raise :class:`Terminated` in the main thread."""
    def handler(signum, frame):
        raise Terminated(signum)
    _install(handler, (signal.SIGTERM, signal.SIGHUP))


@contextlib.contextmanager
def stop_flag():
    """Inside the ``with``, SIGINT, SIGTERM and SIGHUP only set ``flag["signum"]`` (and
    ``flag["asked"]``, the signal's name); the previous handlers come back afterwards."""
    flag = {"asked": None, "signum": None}

    def handler(signum, frame):
        flag["signum"] = signum
        flag["asked"] = NAMES.get(signum, str(signum))

    previous = _install(handler, tuple(EXIT_STATUS))
    try:
        yield flag
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


__all__ = ["EXIT_STATUS", "Terminated", "exit_status", "raise_on_termination", "stop_flag"]
