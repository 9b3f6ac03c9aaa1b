"""Arrays computed once and kept on disk: a ``.npz`` file per key, written atomically.

:func:`cached_arrays` reads the arrays of a file when it is there, reads and passes the caller's
check; otherwise it computes them, writes them through a temporary file renamed into place (two
processes at once each write a whole file) and returns them. A cache that cannot be written or
read is passed over: the arrays are computed as before. Imports nothing of the project's.
"""

import os
import tempfile
from pathlib import Path

import numpy as np


def user_folder(kind):
    """``$XDG_DATA_HOME/albedo-cosim/<kind>`` (default ``~/.local/share/albedo-cosim/<kind>``),
    not created here."""
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local",
                                                           "share")
    return Path(base) / "albedo-cosim" / kind


def cached_arrays(path, compute, valid=None):
    """{name: array} from the ``.npz`` file ``path``, or ``compute()`` (a dict of arrays) written
    there. ``valid(arrays)``: False sends a file read back to be computed again."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        if valid is None or valid(arrays):
            return arrays
    except (OSError, ValueError, EOFError, KeyError):
        pass
    arrays = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as out:
                np.savez(out, **arrays)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        pass                          # a read-only cache: computed again next time
    return arrays
