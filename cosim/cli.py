"""The ``albedo-cosim`` command line."""

import argparse
import os
import sys
import time
from pathlib import Path


def _cmd_build(args):
    import shutil
    import tempfile

    from .runtime.build import SLAVES, build_all
    from .runtime.outputs import OutputFile

    inputs = [(p, f"--{k.replace('_', '-')}") for k, p in (("constellation", args.constellation),
                                                          ("albedo_map", args.albedo_map)) if p]
    outs = {model: OutputFile(Path(args.out) / f"{model}.fmu", force=args.force, inputs=inputs)
            for model in SLAVES}
    for out in outs.values():
        out.check()
    t0 = time.perf_counter()
    try:
        for out in outs.values():
            out.open()                      # each FMU locked under its partial name while built
        with tempfile.TemporaryDirectory(prefix="albedo_cosim_build_") as tmp:
            paths = build_all(tmp, args.constellation, args.albedo_map, args.fmi_version)
            for model, path in paths.items():
                with open(path, "rb") as src, outs[model].file() as dst:
                    shutil.copyfileobj(src, dst)
                outs[model].commit()
    finally:
        for out in outs.values():
            out.discard()
    for out in outs.values():
        print(f"built {out.final}  ({out.final.stat().st_size / 1024:.0f} KiB)")
    print(f"{len(outs)} FMI {args.fmi_version}.0 FMUs in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_sweep(args):
    import tempfile

    from .analysis import sweeps
    from .runtime.outputs import OutputFile

    stem = "fig14_altitude" if args.kind == "altitude" else "fig15_longitude"
    outs = [OutputFile(Path(args.out) / f"{stem}{suffix}", force=args.force, option="--out")
            for suffix in (".csv", ".png")]
    for out in outs:
        out.check()
    maps = sweeps.load_maps(args.map_clear, args.map_all)
    for sky, amap in maps.items():
        print(f"{sky}-sky map: {amap.name} ({amap.shape[0]}x{amap.shape[1]})")
    with tempfile.TemporaryDirectory(prefix="albedo_cosim_sweep_") as tmp:
        if args.kind == "altitude":
            header, rows = sweeps.altitude_sweep(tmp, maps, args.lat, args.lon)
        else:
            header, rows, std = sweeps.longitude_sweep(tmp, maps, args.alt_km)
        _publish(Path(tmp), outs)
    if args.kind == "altitude":
        print(f"wrote {outs[0].final} and {outs[1].final} ({len(rows)} altitudes)")
        print("alt_km  " + "  ".join(h.replace("_A", "") for h in header[1:5]))
        for row in rows[[0, 3, 10, -1]]:
            print(f"{row[0]:6.0f}  " + "  ".join(f"{v:.4f}" for v in row[1:5]))
    else:
        print(f"wrote {outs[0].final} and {outs[1].final} ({len(rows)} longitudes)")
        print("standard deviation over longitude of the face-4 CSS-1 albedo current [A]:")
        print(sweeps.std_table(std))
    return 0


def _publish(folder, outs):
    """Each OutputFile's file, made in ``folder`` under the target's name, put in place."""
    import shutil

    try:
        for out in outs:
            out.open()
        for out in outs:
            with open(folder / out.path.name, "rb") as src, out.file() as dst:
                shutil.copyfileobj(src, dst)
            out.commit()
    finally:
        for out in outs:
            out.discard()


def _cmd_data(args):
    from fmus.css_albedo import data

    if args.action == "list":
        for name, what, where in data.listing():
            print(f"{name:40s} {what}\n{'':40s} {where}")
        print(f"(data folder: ${data.ENV_FOLDER} = {os.environ.get(data.ENV_FOLDER) or 'not set'}; "
              f"cache: {data.cache_dir()})")
        return 0
    if not args.names:
        print("albedo-cosim data fetch: error: name the maps to fetch (see 'albedo-cosim data "
              "list'), e.g. albedo-cosim data fetch Earth_ALB_2018_CERES_Clear_1x1.csv",
              file=sys.stderr)
        return 2
    for name in args.names:
        path = data.fetch(name)
        print(f"{name}: {path} (SHA-256 verified)")
    return 0


class _Progress:
    """A one-line progress bar on stderr when it is a terminal; silent otherwise."""

    def __init__(self):
        self.enabled = sys.stderr.isatty()
        self.start = time.perf_counter()

    def __call__(self, k, steps):
        if not self.enabled:
            return
        frac = k / steps
        bar = "#" * int(30 * frac)
        rate = (time.perf_counter() - self.start) / k * 1e3
        print(f"\r[{bar:<30}] {frac:5.1%}  step {k}/{steps}  {rate:.2f} ms/step", end="",
              file=sys.stderr, flush=True)

    def done(self):
        if self.enabled:
            print(file=sys.stderr)


def _cmd_run(args):
    from .runtime import master, scenario
    from .runtime.checkpoint import Checkpoints, auto_every, every_steps
    from .runtime.outputs import OutputFile
    from .runtime.validate import input_files

    sc = scenario.load(args.scenario, seed=args.seed, stop_time=args.stop_time,
                       step_size=args.step_size)
    scenario.apply_overrides(sc, args.set)
    out = OutputFile(args.out, force=args.force, inputs=input_files(sc))
    out.check()                             # refused before any work: nothing written
    every = (auto_every(sc.stop_time, sc.step_size) if args.checkpoint_every is None
             else args.checkpoint_every)
    hook = Checkpoints(every) if every > 0 else None
    if hook is not None:                    # a whole number of steps, or refused now
        every_steps(every, sc.step_size, "--checkpoint-every" if args.checkpoint_every
                    is not None else f"the default checkpoint interval ({every:g} s)")
    from .analysis.evaluate import summary_topics
    return _stepped("run", sc, out, lambda progress: master.run(
        sc, out, progress=progress, fmi_version=args.fmi_version, checkpoints=hook,
        keep=summary_topics))


def _cmd_resume(args):
    from .runtime.outputs import OutputFile
    from .runtime.resume import choose, resume, scenario_of
    from .runtime.validate import input_files

    checkpoint, _ = choose(args.log, args.at)
    sc = scenario_of(checkpoint, args.stop_time)       # refusals before any work
    out = OutputFile(args.out, force=args.force,
                     inputs=[(args.log, "the log resumed")] + input_files(sc))
    out.check()
    return _stepped("resume", sc, out, lambda progress: resume(
        args.log, out, args.at, args.stop_time, progress=progress)[0])


def _stepped(command, sc, out, start):
    """Run ``start(progress)`` (a run of ``sc`` logging to ``out``) and report as ``run`` does:
    the exit status, where the log is, the summary lines."""
    from .runtime import master, stopping

    progress = _Progress()
    try:
        summary = start(progress)
    except master.Interrupted as exc:
        progress.done()
        done = exc.summary.steps if exc.summary else 0
        print(f"albedo-cosim {command}: interrupted ({stopping.NAMES.get(exc.signum, 'a signal')}) "
              f"after {done} steps; {_kept(out, done * sc.step_size)}", file=sys.stderr)
        return stopping.exit_status(exc)
    except master.RunError as exc:
        progress.done()
        if exc.step is not None:            # it stepped: the log up to the failure is kept
            print(f"albedo-cosim {command}: error: {exc}\n{_kept(out, exc.step * sc.step_size)}",
                  file=sys.stderr)
            return 1
        # refused at initialisation (a parameter the model does not accept): one line, the
        # model's own reason; nothing was written
        print(f"albedo-cosim {command}: error: instance '{exc.instance}' refused to initialise: "
              f"{_first_error(exc)} (nothing written)", file=sys.stderr)
        return 2
    progress.done()
    print(f"{sc.name}: {summary.steps} steps of {sc.step_size:g} s; wrote {summary.path}")
    from .analysis.evaluate import summary_lines, summary_topics
    log = summary.log                       # kept as the run wrote it (master.run's keep)
    if log is None:
        from .runtime.mcapread import read_log
        log = read_log(summary.path, keep=summary_topics)
    for line in summary_lines(log):
        print(line)
    stepped = max(1, summary.steps - summary.first)     # a resumed run: from its checkpoint
    print(f"({summary.seconds:.1f} s, {summary.loop_seconds / stepped * 1e3:.2f} "
          f"ms/step after {summary.seconds - summary.loop_seconds:.1f} s of set-up)", file=sys.stderr)
    return 0


def _kept(out, t):
    """Where the log of a run that stopped early is, for the user."""
    if out.final is None:
        return f"nothing was written ({out.path} is unchanged)"
    if out.final == out.path:
        return f"{out.path} is complete up to t = {t:g} s"
    return f"the log up to t = {t:g} s is in {out.final}; {out.path} is unchanged (the old file)"


def _first_error(exc):
    """The model's own reason for a failed FMI call: its first error message, on one line."""
    for line in exc.log:
        if "[error]" in line:
            text = line.split("[error]", 1)[1].strip()
            return text.split("\n")[0]
    return str(exc).split("\n")[0]


def _cmd_layout(args):
    from .runtime.layout import write_layout
    from .runtime.outputs import OutputFile

    out = OutputFile(args.out, force=args.force)
    out.check()
    path = write_layout(out)
    print(f"wrote {path} (in Foxglove: Layouts, Import from file; then open a run's .mcap)")
    return 0


def _cmd_scenarios(args):
    import re
    import textwrap

    from .runtime.scenario import builtin_scenarios, load

    for name in builtin_scenarios():
        sc = load(name)
        text = " ".join(sc.description.split())
        # the first sentence: a full stop before a capital, not one of an abbreviation
        first = re.split(r"(?<!\bSec\.)(?<!\bFig\.)(?<!\bEq\.)(?<!\be\.g\.)(?<!\bi\.e\.)(?<=\.)\s+(?=[A-Z]|--)",
                         text, maxsplit=1)[0] if text else ""
        head = f"{name:24s} {sc.stop_time:7g} s  {len(sc.instances):2d} instances  "
        print(textwrap.fill(first, width=100, initial_indent=head, break_on_hyphens=False,
                            subsequent_indent=" " * len(head)))
    return 0


def _cmd_inspect(args):
    from .runtime import inspection

    target = Path(args.file)
    if args.timing:
        return inspection.timing(target)
    if target.suffix == ".fmu" or (target.is_file() and inspection.is_fmu(target)):
        return inspection.fmu(target)
    if target.suffix == ".toml" or (not target.exists() and not target.suffix):
        return inspection.scenario(args.file)
    return inspection.log(target)


def _cmd_plot(args):
    from .runtime.mcapread import read_log
    from .runtime.outputs import OutputFile

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = OutputFile(args.out, force=args.force, inputs=[(args.file, "the log plotted")])
    out.check()
    kinds = plt.figure().canvas.get_supported_filetypes()
    plt.close("all")
    fmt = Path(args.out).suffix.lstrip(".").lower()
    if fmt not in kinds:
        raise ValueError(f"--out {args.out}: name an image file ending in one of "
                         f"{', '.join('.' + k for k in sorted(kinds))} (e.g. "
                         f"{Path(args.out).with_suffix('.png').name})")
    log = read_log(args.file)
    if not log.topics:
        raise ValueError(f"{args.file} is not an MCAP log ({log.problem or 'nothing readable'})")
    if log.damage:
        print(f"albedo-cosim plot: warning: {args.file} is damaged, plotting what was recovered: "
              f"{log.damage[0]}", file=sys.stderr)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for spec in args.signal:
        try:
            t, values = log.signal(spec)
        except (KeyError, ValueError) as exc:
            raise ValueError(f"--signal {spec}: {exc.args[0] if exc.args else exc}") from None
        if values.ndim == 2:
            for i in range(values.shape[1]):
                ax.plot(t, values[:, i], label=f"{spec}[{i + 1}]")
        else:
            ax.plot(t, values, label=spec)
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(args.file)
    fig.tight_layout()
    with out:
        out.open()
        with out.file() as f:
            fig.savefig(f, format=fmt, dpi=110)
        out.commit()
    print(f"wrote {out.final}")
    return 0


def _export_target(args):
    """(scenario with the command's overrides, its checked OutputFile) of an export command."""
    from .runtime.outputs import OutputFile
    from .runtime.scenario import apply_overrides, load
    from .runtime.validate import input_files

    sc = apply_overrides(load(args.scenario, seed=args.seed, stop_time=args.stop_time), args.set)
    out = OutputFile(args.out, force=args.force, inputs=input_files(sc))
    out.check()
    return sc, out


def _cmd_export_ssp(args):
    from .runtime.ssp import export_ssp

    sc, out = _export_target(args)
    export_ssp(sc, out, say=lambda line: print(line, file=sys.stderr))
    print(f"wrote {out.final} ({len(sc.instances)} components, "
          f"{out.final.stat().st_size / 1024:.0f} KiB)")
    return 0


def _cmd_export_fmu(args):
    from .runtime.outputs import OutputError
    from .runtime.system_fmu import export_fmu

    if not args.out.endswith(".fmu"):
        raise OutputError(f"--out {args.out} must end in .fmu")
    sc, out = _export_target(args)
    export_fmu(sc, out, say=lambda line: print(line, file=sys.stderr))
    print(f"wrote {out.final} ({len(sc.instances)} instances: {', '.join(sc.instances)}; "
          f"{out.final.stat().st_size / 1024:.0f} KiB)")
    return 0


def _cmd_montecarlo(args):
    from .analysis.montecarlo import run_campaign

    progress = _Progress()
    summary = run_campaign(args.scenario, args.runs, args.out, workers=args.workers,
                           scheduler=args.scheduler, master_seed=args.seed,
                           overrides=args.set, stop_time=args.stop_time, keep_mcap=args.mcap,
                           progress=progress, force=args.force)
    progress.done()
    print(f"{summary['scenario']}: {summary['ok']} of {summary['runs']} runs ok, "
          f"{summary['failed']} failed; wrote {args.out}/summary.json")
    for key, value in summary["mean"].items():
        print(f"  mean {key}: {value:.4g}")
    return 0 if summary["failed"] == 0 else 1


def _cmd_reproduce(args):
    from .analysis.reproduce import reproduce

    report = reproduce(args.out, runs=args.runs, seeds=args.seeds, workers=args.workers,
                       orbits=args.orbits, say=lambda line: print(line, file=sys.stderr),
                       force=args.force)
    print(f"wrote {report}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error on one line (and exit status 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def make_parser():
    parser = _Parser(
        prog="albedo-cosim",
        description="Coarse-sun-sensor albedo co-simulation (FMI 2.0 FMUs on FMPy). Exit status: "
                    "0 done, 1 failed while running, 2 bad input (nothing written or changed), "
                    "130 / 143 interrupted by SIGINT / SIGTERM or SIGHUP (the log complete).")
    from fmus import __version__
    parser.add_argument("--version", action="version", version=f"albedo-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_build(sub)
    _add_run(sub)
    _add_resume(sub)
    _add_layout(sub)
    _add_export_ssp(sub)
    _add_export_fmu(sub)
    _add_montecarlo(sub)
    _add_reproduce(sub)
    _add_scenarios(sub)
    _add_inspect(sub)
    _add_plot(sub)
    _add_sweep(sub)
    _add_data(sub)
    return parser


FORCE = "replace the outputs if they exist (without it an existing output is refused)"


def _number(option, parse=float):
    from .runtime.validate import option_type
    return option_type(option, parse)


def _add_build(sub):
    p = sub.add_parser("build", help="build every FMU of the project")
    p.add_argument("--out", default="build/fmus", help="output folder (default: build/fmus)")
    p.add_argument("--constellation", help="CSS constellation TOML file or bundled name "
                   "(paper-6x4, one-per-face; default paper-6x4)")
    p.add_argument("--albedo-map", help="albedo map file or catalogue name to bundle into "
                   "CssAlbedo.fmu (default: none; chosen at run time)")
    p.add_argument("--force", action="store_true", help=FORCE)
    _add_fmi_version(p, "build")
    p.set_defaults(func=_cmd_build)


def _add_fmi_version(p, verb):
    p.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help=f"{verb} the project's FMUs as FMI 2.0 (pythonfmu, the default) or FMI 3.0 "
                   "(pythonfmu3, from the extra albedo-cosim[fmi3]) co-simulation FMUs")


def _add_scenario_options(p, what):
    p.add_argument("scenario", help="a scenario file or a built-in name (see 'albedo-cosim "
                   "scenarios')")
    p.add_argument("--stop-time", type=_number("--stop-time"), metavar="S",
                   help=f"override the scenario's stop time [s] for {what}")
    p.add_argument("--seed", type=_number("--seed", int), metavar="N",
                   help="override the scenario's master seed (each instance's seed derives "
                   "from it)")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="override a parameter (repeatable); VALUE is read as TOML: 3, true, "
                   "\"text\", [1, 0, 0]; shared.NAME=VALUE sets a [shared] value")


def _add_run(sub):
    p = sub.add_parser("run", help="run a scenario and log every signal to MCAP")
    _add_scenario_options(p, "this run")
    p.add_argument("--step-size", type=_number("--step-size"), metavar="H",
                   help="override the scenario's communication step [s]; the stop time must be "
                   "a whole number of steps (every estimator constant is per second)")
    p.add_argument("--out", required=True, metavar="FILE.mcap", help="the MCAP file to write")
    p.add_argument("--checkpoint-every", type=_number("--checkpoint-every"), metavar="S",
                   help="store every FMU's state and the master's in the log every S simulated "
                   "seconds (a whole number of steps; 0: none), for 'albedo-cosim resume'; "
                   "default: every 600 s in runs of an hour or more, none in shorter ones")
    p.add_argument("--force", action="store_true", help=FORCE)
    _add_fmi_version(p, "run")
    p.set_defaults(func=_cmd_run)


def _add_resume(sub):
    p = sub.add_parser("resume", help="continue a run from a checkpoint of its log (also of a log "
                       "cut short by SIGKILL), writing the whole run from t = 0 to a new log")
    p.add_argument("log", metavar="LOG.mcap", help="the log of a run made with --checkpoint-every")
    p.add_argument("--out", required=True, metavar="NEW.mcap", help="the MCAP file to write")
    p.add_argument("--at", type=_number("--at"), metavar="T",
                   help="resume from the last checkpoint at or before t = T s (default: the last "
                   "in the log)")
    p.add_argument("--stop-time", type=_number("--stop-time"), metavar="S",
                   help="the continued run's stop time [s] (default: the run's)")
    p.add_argument("--force", action="store_true", help=FORCE)
    p.set_defaults(func=_cmd_resume)


def _add_layout(sub):
    p = sub.add_parser("layout", help="write the Foxglove layout for reviewing a run (3D scene in "
                       "B and B_est, error against 3 sigma, currents, albedo)")
    p.add_argument("--out", required=True, metavar="FILE.json", help="the layout file to write")
    p.add_argument("--force", action="store_true", help=FORCE)
    p.set_defaults(func=_cmd_layout)


def _add_export_ssp(sub):
    p = sub.add_parser("export-ssp", help="export a scenario as an SSP 1.0 archive")
    _add_scenario_options(p, "the exported default experiment")
    p.add_argument("--out", required=True, metavar="FILE.ssp", help="the .ssp file to write")
    p.add_argument("--force", action="store_true", help=FORCE)
    p.set_defaults(func=_cmd_export_ssp)


def _add_export_fmu(sub):
    p = sub.add_parser("export-fmu", help="a scenario as one FMI 2.0 co-simulation FMU (its "
                       "FMUs, parameters and connections inside)")
    p.add_argument("scenario", help="a scenario file or a built-in name (see 'albedo-cosim "
                   "scenarios')")
    p.add_argument("--out", required=True, metavar="FILE.fmu", help="the FMU file to write")
    p.add_argument("--stop-time", type=_number("--stop-time"), metavar="S",
                   help="the FMU's default stop time [s] (default: the scenario's)")
    p.add_argument("--seed", type=_number("--seed", int), metavar="N",
                   help="master seed from which every instance's seed is derived (default: the "
                   "scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="override a parameter, as for run (repeatable); VALUE is read as TOML")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    p.set_defaults(func=_cmd_export_fmu)


def _add_montecarlo(sub):
    p = sub.add_parser("montecarlo", help="a seeded Monte Carlo campaign on Dask (resumable)")
    p.add_argument("scenario", help="a scenario file or a built-in name (see 'albedo-cosim "
                   "scenarios')")
    p.add_argument("--runs", type=_number("--runs", int), required=True, metavar="N",
                   help="number of runs; run i has a seed derived from --seed and i")
    p.add_argument("--workers", type=_number("--workers", int), default=2, metavar="W",
                   help="local worker processes (default 2)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of an existing Dask scheduler (tcp://host:port)")
    p.add_argument("--seed", type=_number("--seed", int), default=0, metavar="N",
                   help="master seed of the campaign (default 0)")
    p.add_argument("--stop-time", type=_number("--stop-time"), metavar="S",
                   help="override the scenario's stop time [s] of every run")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="override a parameter of every run (repeatable); VALUE is read as TOML")
    p.add_argument("--mcap", action="store_true", help="keep each run's MCAP log in OUT/runs/")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="campaign folder (resumed if it holds this campaign)")
    p.add_argument("--force", action="store_true", help="replace a campaign folder that holds "
                   "another campaign")
    p.set_defaults(func=_cmd_montecarlo)


def _add_reproduce(sub):
    from .runtime.validate import seeds_type

    p = sub.add_parser("reproduce", help="the paper's tables and figures in one command")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--runs", type=_number("--runs", int), default=100, metavar="N",
                   help="Monte Carlo runs per case (default 100)")
    p.add_argument("--seeds", type=seeds_type, default=(1, 2, 3), metavar="N,N,...",
                   help="seeds of Tables 4 and 5 (default 1,2,3)")
    p.add_argument("--workers", type=_number("--workers", int), default=2, metavar="W",
                   help="Dask worker processes (default 2)")
    p.add_argument("--orbits", type=_number("--orbits"), default=3.0, metavar="K",
                   help="orbits in Fig. 17, and of 6000 s in the runs on real photodiodes "
                   "(default 3)")
    p.add_argument("--force", action="store_true", help="write into a folder that holds other "
                   "files (files of the same names are replaced; campaigns resume)")
    p.set_defaults(func=_cmd_reproduce)


def _add_scenarios(sub):
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)


def _add_inspect(sub):
    p = sub.add_parser("inspect", help="an MCAP log (topics, counts, time span, metadata, damage), "
                       "an FMU or a scenario (parameters with units, defaults, allowed values)")
    p.add_argument("file", metavar="FILE", help="an .mcap log, an .fmu file, or a scenario "
                   "(a .toml file or a built-in name)")
    p.add_argument("--timing", action="store_true", help="of a log: each instance's doStep wall "
                   "time and the master's (mean, p50, p99 per step) and their share of the "
                   "stepping loop, from its /timing topic")
    p.set_defaults(func=_cmd_inspect)


def _add_plot(sub):
    p = sub.add_parser("plot", help="plot signals of an MCAP log to an image")
    p.add_argument("file", metavar="LOG.mcap", help="the MCAP log to plot from")
    p.add_argument("--signal", action="append", required=True, metavar="INSTANCE.VAR",
                   help="a signal such as truth.omega_BN_B or 'css.I[3]' (repeatable; quote "
                   "the brackets for the shell)")
    p.add_argument("--out", required=True, metavar="FILE.png",
                   help="the image to write (.png, .pdf, .svg, ...)")
    p.add_argument("--force", action="store_true", help=FORCE)
    p.set_defaults(func=_cmd_plot)


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="the paper's Scenario 1 sweeps (Fig. 14, Fig. 15)")
    p.add_argument("kind", choices=["altitude", "longitude"],
                   help="altitude (Fig. 14, 500-20000 km) or longitude (Fig. 15, five latitudes)")
    p.add_argument("--out", default="results/scenario1", metavar="DIR",
                   help="output folder (default results/scenario1)")
    p.add_argument("--map-clear", help="clear-sky map (default Earth_ALB_2018_CERES_Clear_1x1.csv)")
    p.add_argument("--map-all", help="all-sky map (default Earth_ALB_2018_CERES_All_1x1.csv)")
    p.add_argument("--lat", type=_number("--lat"), default=0.0,
                   help="altitude sweep: latitude [deg] (default 0)")
    p.add_argument("--lon", type=_number("--lon"), default=0.0,
                   help="altitude sweep: longitude [deg] (default 0)")
    p.add_argument("--alt-km", type=_number("--alt-km"), default=800.0,
                   help="longitude sweep: altitude [km] (default 800)")
    p.add_argument("--force", action="store_true", help=FORCE)
    p.set_defaults(func=_cmd_sweep)


def _add_data(sub):
    p = sub.add_parser("data", help="list or fetch the public albedo maps (SHA-256 pinned)")
    p.add_argument("action", choices=["list", "fetch"],
                   help="list: the maps and where each one is; fetch: download into the cache")
    p.add_argument("names", nargs="*", help="map names for fetch (see 'data list')")
    p.set_defaults(func=_cmd_data)


def _error_text(exc):
    """One line for an error: a KeyError's text, an OSError's file and reason."""
    if isinstance(exc, KeyError) and exc.args:
        text = str(exc.args[0])
    elif isinstance(exc, OSError) and exc.filename:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc)
    return " | ".join(line.strip() for line in text.splitlines() if line.strip())


def run_cli(argv=None):
    """Parse ``argv`` and run the command; returns the exit status (0 done, 1 failed while running,
    2 bad input, 130 / 143 interrupted)."""
    from .runtime import stopping

    parser = make_parser()
    args = parser.parse_args(argv)
    stopping.raise_on_termination()
    try:
        return args.func(args)
    except KeyboardInterrupt as exc:
        print(f"albedo-cosim {args.command}: interrupted ({exc.args[0] if exc.args else 'SIGINT'})",
              file=sys.stderr)
        return stopping.exit_status(exc)
    except BrokenPipeError:                 # e.g. 'albedo-cosim inspect FILE | head'
        return 0
    except (ValueError, RuntimeError, OSError, KeyError, LookupError) as exc:
        print(f"albedo-cosim {args.command}: error: {_error_text(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:                # anything else is a bug of ours: one line, status 1
        print(f"albedo-cosim {args.command}: internal error: {type(exc).__name__}: {exc} (set "
              "ALBEDO_COSIM_TRACEBACK=1 for the traceback)", file=sys.stderr)
        if os.environ.get("ALBEDO_COSIM_TRACEBACK") == "1":
            import traceback
            traceback.print_exc()
        return 1


def main(argv=None):
    return run_cli(argv)


if __name__ == "__main__":
    sys.exit(main())
