"""albedo-cosim co-simulation side: FMU build, the master, scenarios, MCAP logging, CLI.

``run_scenario(scenario, ...)`` runs a scenario and returns its signals as numpy arrays::

    result = run_scenario("demo", stop_time=60)
    truth = result.instance("truth")          # {"time": (n,), "sigma_BN": (n, 3), ...}
    t, current = result.signal("css.I[13]")
"""

import os
import tempfile

from fmus import __version__


def run_scenario(scenario, out=None, stop_time=None, seed=None, overrides=(), say=None,
                 fmi_version=2):
    """Run ``scenario`` (a file or a built-in name) and return the logged signals.

    ``out``: an .mcap path to keep (default: a temporary file, removed afterwards); ``stop_time``
    [s] and ``seed`` override the scenario's; ``overrides``: ``"instance.param=value"`` texts;
    ``fmi_version``: run the project FMUs as FMI 2.0 (default) or FMI 3.0 FMUs.
    Returns a :class:`cosim.runtime.mcapread.LogData`: ``.instance(name)``, ``.signal("inst.var[i]")``.
    """
    from .runtime.master import run
    from .runtime.mcapread import read_log
    from .runtime.scenario import apply_overrides, load

    sc = apply_overrides(load(scenario, seed=seed, stop_time=stop_time), overrides)
    quiet = say or (lambda line: None)
    if out is not None:
        run(sc, out, say=quiet, fmi_version=fmi_version)
        return read_log(out)
    folder = tempfile.mkdtemp(prefix="albedo_cosim_run_")
    path = os.path.join(folder, "run.mcap")
    try:
        run(sc, path, say=quiet, fmi_version=fmi_version)
        return read_log(path)
    finally:
        if os.path.exists(path):
            os.unlink(path)
        os.rmdir(folder)


__all__ = ["__version__", "run_scenario"]
