"""What a command writes: one overwrite rule, a temporary name beside the target, a lock.

The rule, for every output of every command (run, plot, build, export-ssp, sweep, montecarlo,
reproduce): an output that already exists is replaced only when the command is given ``--force``;
without it the command refuses (exit 2) before doing any work. An output is refused as well when it
is also an input of the same command, or when another command is writing it.

A file output ``DIR/NAME.EXT`` is written as ``DIR/NAME.partial.EXT`` (a visible name, the suffix
kept so that viewers open it), locked with ``flock`` for as long as it is written, and renamed over
the target only when it is complete: the target is at every moment either the old file or the
complete new one. The lock is the partial file itself, so a second command on the same output
finds it locked and refuses; a partial file that is not locked was left by a command that was
killed outright (SIGKILL, a power cut), holds what that command had written, and is replaced only
with ``--force``. A run that stops early (an FMU failing, Ctrl-C, SIGTERM) keeps its log: at the
target when there was no old file, else beside it as ``NAME.failed.EXT`` / ``NAME.interrupted.EXT``
so that the old file is kept (see :meth:`OutputFile.set_aside`).

A folder output (a Monte Carlo campaign, a reproduction) is locked as a folder (``flock`` on the
folder itself) while the command writes into it; its files are written the same way, one by one.
"""

import fcntl
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

from .scenario import ScenarioError


class OutputError(ScenarioError):
    """An output cannot be written: it exists (no --force), is an input, or is in use."""


def partial_path(path):
    """``DIR/NAME.partial.EXT`` for ``DIR/NAME.EXT`` (``DIR/NAME.partial`` without a suffix)."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix}")


def aside_path(path, status):
    """``DIR/NAME.<status>.EXT``: where a run that ended ``status`` keeps its log beside an old one."""
    path = Path(path)
    return path.with_name(f"{path.stem}.{status}{path.suffix}")


def same_file(a, b):
    """True if the paths ``a`` and ``b`` name the same file (or would, once created)."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _locked(fd):
    """Try to take the exclusive lock of ``fd`` without waiting; False if another holds it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False


def _make_parents(folder):
    """Create ``folder`` and its missing parents; returns the folders created, deepest last."""
    created = []
    folder = Path(folder)
    missing = []
    while not folder.exists():
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    for f in reversed(missing):
        try:
            f.mkdir()
            created.append(f)
        except FileExistsError:
            pass
    return created


def _remove_empty(folders):
    for f in reversed(folders):
        try:
            f.rmdir()
        except OSError:
            break


class OutputFile:
    """One output file of a command. ``OutputFile(path, force=False, inputs=(), option="--out")``.

    ``check()`` refuses (OutputError) without touching anything; ``open()`` checks, creates and
    locks the partial file and returns its descriptor; then exactly one of ``commit()`` (rename over
    the target), ``set_aside(status)`` (keep an early-ended run's file, sparing an old target) or
    ``discard()``. As a context manager it discards whatever was not committed.
    """

    def __init__(self, path, force=False, inputs=(), option="--out"):
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.force = force
        # [(path, what it is)]; a bare path is "an input"
        self.inputs = [(Path(p), "an input") if isinstance(p, (str, os.PathLike))
                       else (Path(p[0]), p[1]) for p in inputs]
        self.option = option
        self.fd = None
        self.existed = False
        self._created = []
        self.final = None           # where the file ended up (commit / set_aside)

    # --- refusals ----------------------------------------------------------------------------
    def _name(self):
        return f"{self.option} {self.path}" if self.option else str(self.path)

    def check(self):
        """Refuse, naming the output and what to do, if it may not be written; no side effects."""
        if self.path.is_dir():
            raise OutputError(f"{self._name()} is a folder; name the file to write "
                              f"(e.g. {self.path / ('out' + (self.path.suffix or '.mcap'))})")
        for path, what in self.inputs:
            if same_file(self.path, path):
                raise OutputError(f"{self._name()} is also an input of this command ({what}); "
                                  f"write the output to another file")
        if self.path.exists() and not self.force:
            how = "pass --force to replace it" if self.option else "remove it first"
            raise OutputError(f"{self._name()} exists; choose another name or {how}")
        if self.partial.exists():
            try:
                fd = os.open(self.partial, os.O_RDONLY)
            except FileNotFoundError:
                return
            try:
                if not _locked(fd):
                    raise OutputError(f"{self._name()} is being written by another albedo-cosim "
                                      f"command ({self.partial} is locked); wait for it or choose "
                                      "another name")
            finally:
                os.close(fd)
            if not self.force:
                raise OutputError(f"{self.partial} is left from a command that was killed (it "
                                  "holds what that command wrote; 'albedo-cosim inspect' reads a "
                                  f"log); move or delete it, or pass --force to replace it")

    # --- writing -----------------------------------------------------------------------------
    def open(self):
        """Check, then create and lock the partial file; returns its descriptor (writable)."""
        self.check()
        self._created = _make_parents(self.path.parent)
        try:
            while True:
                try:
                    fd = os.open(self.partial, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
                    fresh = True
                except FileExistsError:
                    try:
                        fd = os.open(self.partial, os.O_RDWR)
                    except FileNotFoundError:
                        continue
                    fresh = False
                if not _locked(fd):
                    os.close(fd)
                    raise OutputError(f"{self._name()} is being written by another albedo-cosim "
                                      "command; wait for it or choose another name")
                if not fresh and not self.force:       # appeared since check(): a killed command's
                    os.close(fd)
                    raise OutputError(f"{self.partial} is left from a command that was killed; "
                                      "move or delete it, or pass --force to replace it")
                if self._same_inode(fd):
                    break
                os.close(fd)                          # replaced meanwhile: try again
            os.ftruncate(fd, 0)
        except BaseException:
            _remove_empty(self._created)
            raise
        self.fd = fd
        self.existed = self.path.exists()
        return fd

    def file(self):
        """A binary file object writing the partial file (its own descriptor; the lock stays)."""
        return os.fdopen(os.dup(self.fd), "wb")

    def _same_inode(self, fd):
        try:
            st = os.stat(self.partial)
        except FileNotFoundError:
            return False
        own = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)

    def _move(self, target):
        if not self._same_inode(self.fd):
            raise OutputError(f"{self.partial} was replaced by another process while this command "
                              f"wrote it; {self.path} is unchanged")
        os.fsync(self.fd)
        os.replace(self.partial, target)
        self._close()
        self.final = Path(target)
        return self.final

    def commit(self):
        """Rename the complete file over the target; returns the target's path."""
        return self._move(self.path)

    def set_aside(self, status):
        """For a file that ended early (``status`` 'failed' or 'interrupted'): the target if there
        was no old file there, else ``NAME.<status>.EXT`` beside it (replacing an older one), so
        that the old file is kept. Returns where the file is."""
        return self._move(aside_path(self.path, status) if self.existed else self.path)

    def discard(self):
        """Remove the partial file (and the folders open() created); the target is untouched."""
        if self.fd is None:
            return
        try:
            if self._same_inode(self.fd):
                os.unlink(self.partial)
        finally:
            self._close()
            _remove_empty(self._created)

    def _close(self):
        if self.fd is not None:
            os.close(self.fd)             # releases the lock
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.discard()
        return False


def write_file(path, writer, force=True, inputs=(), option=None, binary=True):
    """Write ``path`` through an :class:`OutputFile`: ``writer(f)`` fills the file object ``f``
    (binary, or text with ``binary=False``); committed when it returns, discarded if it raises."""
    out = OutputFile(path, force=force, inputs=inputs, option=option)
    with out:
        out.open()
        if binary:
            with out.file() as f:
                writer(f)
        else:
            with os.fdopen(os.dup(out.fd), "w", newline="") as f:
                writer(f)
        return out.commit()


def copy_file(source, target, force=True, option=None):
    """Copy ``source`` to ``target`` under the rule (partial name, rename when complete)."""
    def copy(f):
        with open(source, "rb") as src:
            shutil.copyfileobj(src, f)
    return write_file(target, copy, force=force, option=option)


class OutputFolder:
    """A folder a command writes into (a campaign, a reproduction), locked while it does.

    ``OutputFolder(path, force=False, option="--out", reuse=None)``: ``reuse(path)`` says whether
    an existing, non-empty folder holds this command's own earlier work (a campaign to resume); such
    a folder, or an empty one, is written without --force; any other existing content needs it.
    ``open()`` checks, creates the folder if needed and takes its lock; ``close()`` releases it
    (and removes the folder if this command created it and left it empty).
    """

    def __init__(self, path, force=False, option="--out", reuse=None):
        self.path = Path(path)
        self.force = force
        self.option = option
        self.reuse = reuse
        self.fd = None
        self._created = []

    def check(self):
        name = f"{self.option} {self.path}" if self.option else str(self.path)
        if self.path.exists() and not self.path.is_dir():
            raise OutputError(f"{name} is a file, not a folder; name a folder to write into")
        if self.path.is_dir() and any(self.path.iterdir()) and not self.force and not (
                self.reuse and self.reuse(self.path)):
            raise OutputError(f"{name} holds other files; choose another folder or pass --force "
                              "to write into it (files of the same names are replaced)")

    def open(self):
        self.check()
        self._created = _make_parents(self.path)
        fd = os.open(self.path, os.O_RDONLY)
        if not _locked(fd):
            os.close(fd)
            _remove_empty(self._created)
            raise OutputError(f"{self.option} {self.path} is in use by another albedo-cosim "
                              "command; wait for it or choose another folder")
        self.fd = fd
        return self.path

    def close(self):
        """Release the lock; a folder this command created is removed if it is still empty."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
        _remove_empty(self._created)

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False


@contextmanager
def replacing(path):
    """``with replacing(p) as tmp:`` write ``tmp`` (``p``'s partial name, same suffix); it is
    renamed over ``p`` when the block ends, removed if it raises. For the files of a folder output."""
    out = OutputFile(path, force=True, option=None)
    with out:
        out.open()
        yield out.partial
        out.commit()


__all__ = ["OutputError", "OutputFile", "OutputFolder", "aside_path", "copy_file", "partial_path",
           "replacing", "same_file", "write_file"]
