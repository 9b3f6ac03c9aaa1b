"""The report's section on real photodiodes (``albedo-cosim reproduce``): paper-attitude-miscal
with calibrate none / bias / full against the same seeds on perfect photodiodes, the calibration
errors against time, and the AR albedo estimate on the miscalibrated photodiodes."""

import json

import numpy as np

from . import evaluate
from .pool import InProcess, Pending
from .tables import ar_miscal_table, miscal_table


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def calibration_figure(path, log, seed):
    """Each calibration's RMS error over the photodiodes against time, with the filter's own
    RMS 1-sigma (dotted): scale factor [%], bias [mA], normal direction [deg]. ``log``: the run's
    log, or its evaluate.calibration_errors."""
    plt = _plt()
    c = log if isinstance(log, dict) else evaluate.calibration_errors(log)
    t = c["time"] / 3600.0
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, key, factor, label in ((axes[0], "scale", 100.0, "scale factor [%]"),
                                   (axes[1], "bias", 1e3, "bias [mA]"),
                                   (axes[2], "normal", 1.0, "normal direction [deg]")):
        err = c[f"{key}_rms" if key != "normal" else "normal_rms_deg"] * factor
        sig = c[f"{key}_sigma_rms" if key != "normal" else "normal_sigma_rms_deg"] * factor
        ax.semilogy(t, np.maximum(err, 1e-6), label="RMS error over the photodiodes")
        ax.semilogy(t, np.maximum(sig, 1e-6), ":", label="the filter's RMS 1-sigma")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"paper-attitude-miscal, calibrate = full (seed {seed})")
    axes[2].set_xlabel("time [h]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def calibration_section(out, seeds, say, stop_time=None, pool=None, priority=0):
    """Run the tables, write ``table_miscal.json``, ``table_miscal_ar.json`` and
    ``fig_calibration.png`` into ``out``; return the report's lines. With ``pool``
    (:mod:`cosim.analysis.pool`), the runs are submitted there and a :class:`pool.Pending` is
    returned, whose ``result()`` writes the files and gives the lines."""
    stop = 18000.0 if stop_time is None else float(stop_time)
    window = (stop * 2.0 / 3.0, stop)                  # the last third: 12000-18000 s
    errors = {}
    table = miscal_table(seeds, window=window, stop_time=stop, errors=errors, pool=pool or InProcess(),
                         priority=priority)
    ar = ar_miscal_table(seeds, window=window, stop_time=stop, pool=pool or InProcess(),
                         priority=priority)

    def finish(results):
        t, a = table.result(), ar.result()
        say("real photodiodes, TAM + CSS EKF: done")
        say("real photodiodes, AR albedo estimate: done")
        return _write_section(out, seeds, window, t, a, errors["calibrate full"])

    pending = Pending(table.handles + ar.handles, finish)
    return pending if pool is not None else pending.result()


def _write_section(out, seeds, window, table, ar, figure_errors):
    (out / "table_miscal.json").write_text(json.dumps(table, indent=1))
    (out / "table_miscal_ar.json").write_text(json.dumps(ar, indent=1))
    calibration_figure(out / "fig_calibration.png", figure_errors, seeds[0])
    perfect = table["perfect"]["mean_deg"]
    lines = ["", "## Real photodiodes: calibration in flight", "",
             "paper-attitude-miscal (each photodiode's scale 3 %, normal 1 deg, bias 5 mA in "
             f"error, 1 sigma), TAM + CSS EKF, mean attitude error over {window[0]:g} < t <= "
             f"{window[1]:g} s [deg], seeds {list(seeds)}; the calibration's RMS error over the "
             "photodiodes at the end:", "",
             "| photodiodes | calibrate | mean error [deg] | x perfect | scale [%] | bias [mA] "
             "| normal [deg] |", "|---|---|---|---|---|---|---|"]
    for row, value in table.items():
        cal = ("", "", "") if row == "perfect" else (
            f"{100 * value['scale_rms']:.2f}", f"{1e3 * value['bias_rms']:.2f}",
            f"{value['normal_rms_deg']:.2f}")
        lines.append(f"| {'perfect' if row == 'perfect' else 'miscalibrated'} | "
                     f"{'-' if row == 'perfect' else row.split()[1]} | {value['mean_deg']:.3f} | "
                     f"{value['mean_deg'] / perfect:.2f} | {cal[0]} | {cal[1]} | {cal[2]} |")
    lines += ["", "![calibration errors](fig_calibration.png)", "",
              "The AR albedo estimate (paper-attitude-ar) on the same photodiodes, RMS norm of the "
              "albedo vector's error over the same window [A]:", "",
              "| photodiodes | AR error [A] | x perfect | filter [deg] |", "|---|---|---|---|"]
    for row, value in ar.items():
        lines.append(f"| {row} | {value['rms_A']:.4f} | "
                     f"{value['rms_A'] / ar['perfect']['rms_A']:.2f} | {value['filter_deg']:.3f} |")
    return lines
