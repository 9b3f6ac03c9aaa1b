"""The ``albedo-cosim`` command line."""

import argparse
import os
import sys
import time


def _cmd_build(args):
    from .runtime.build import build_all

    t0 = time.perf_counter()
    paths = build_all(args.out, args.constellation, args.albedo_map, args.fmi_version)
    for model, path in paths.items():
        print(f"built {path}  ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"{len(paths)} FMI {args.fmi_version}.0 FMUs in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_sweep(args):
    from .analysis import sweeps

    maps = sweeps.load_maps(args.map_clear, args.map_all)
    for sky, amap in maps.items():
        print(f"{sky}-sky map: {amap.name} ({amap.shape[0]}x{amap.shape[1]})")
    if args.kind == "altitude":
        header, rows = sweeps.altitude_sweep(args.out, maps, args.lat, args.lon)
        print(f"wrote {args.out}/fig14_altitude.csv and .png ({len(rows)} altitudes)")
        print("alt_km  " + "  ".join(h.replace("_A", "") for h in header[1:5]))
        for row in rows[[0, 3, 10, -1]]:
            print(f"{row[0]:6.0f}  " + "  ".join(f"{v:.4f}" for v in row[1:5]))
    else:
        header, rows, std = sweeps.longitude_sweep(args.out, maps, args.alt_km)
        print(f"wrote {args.out}/fig15_longitude.csv and .png ({len(rows)} longitudes)")
        print("standard deviation over longitude of the face-4 CSS-1 albedo current [A]:")
        print(sweeps.std_table(std))
    return 0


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
    from pathlib import Path

    from .runtime import master

    from .runtime import scenario

    out = Path(args.out)
    if out.exists() and not args.force:
        print(f"albedo-cosim run: {out} exists; choose another --out or pass --force to "
              "overwrite it", file=sys.stderr)
        return 2
    sc = scenario.load(args.scenario, seed=args.seed, stop_time=args.stop_time)
    if args.step_size is not None:
        scenario.set_step_size(sc, args.step_size)
    scenario.apply_overrides(sc, args.set)
    out.parent.mkdir(parents=True, exist_ok=True)
    # an existing file is replaced only by a run that got as far as stepping: the new log goes to
    # a file beside it first (without one to keep, straight to --out, so that a killed run
    # leaves its messages there)
    target = out.with_name(f".{out.name}.partial-{os.getpid()}") if out.exists() else out
    progress = _Progress()
    try:
        summary = master.run(sc, target, progress=progress, fmi_version=args.fmi_version)
    except master.Interrupted as exc:
        progress.done()
        _settle(target, out, keep=True)
        done = exc.summary.steps if exc.summary else 0
        print(f"albedo-cosim run: interrupted after {done} steps; {out} is complete up to "
              f"t = {done * sc.step_size:g} s", file=sys.stderr)
        return 130
    except master.RunError as exc:
        progress.done()
        if exc.step:                        # it stepped: the log up to the failure is kept
            _settle(target, out, keep=True)
            print(f"albedo-cosim run: error: {exc}", file=sys.stderr)
            return 1
        # refused at initialisation (a parameter the model does not accept): one line, the
        # model's own reason; the log of the attempt is dropped if it would replace a file
        kept = _settle(target, out, keep=True) if target == out else _settle(target, out, False)
        print(f"albedo-cosim run: error: instance '{exc.instance}' refused to initialise: "
              f"{_first_error(exc)}" + ("" if kept else f" ({out} is unchanged)"),
              file=sys.stderr)
        return 2
    except BaseException:
        _settle(target, out, keep=False)
        raise
    _settle(target, out, keep=True)
    progress.done()
    print(f"{sc.name}: {summary.steps} steps of {sc.step_size:g} s; wrote {out}")
    from .analysis.evaluate import summary_lines
    from .runtime.mcapread import read_log
    for line in summary_lines(read_log(out)):
        print(line)
    print(f"({summary.seconds:.1f} s, {summary.loop_seconds / max(1, summary.steps) * 1e3:.2f} "
          f"ms/step after {summary.seconds - summary.loop_seconds:.1f} s of set-up)", file=sys.stderr)
    return 0


def _first_error(exc):
    """The model's own reason for a failed FMI call: its first error message, on one line."""
    for line in exc.log:
        if "[error]" in line:
            text = line.split("[error]", 1)[1].strip()
            return text.split("\n")[0]
    return str(exc).split("\n")[0]


def _settle(written, out, keep):
    """Put the log ``written`` in place as ``out`` (keep) or drop it; True if ``out`` is new."""
    if written == out:
        return True
    if keep:
        os.replace(written, out)
        return True
    if os.path.exists(written):
        os.unlink(written)
    return False


def _cmd_scenarios(args):
    from .runtime.scenario import builtin_scenarios, load

    for name in builtin_scenarios():
        sc = load(name)
        first = sc.description.strip().split("\n")[0] if sc.description else ""
        print(f"{name:24s} {sc.stop_time:7g} s  {len(sc.instances)} instances  {first}")
    return 0


def _cmd_inspect(args):
    import json

    from .runtime.mcapread import read_log

    log = read_log(args.file)
    if not log.complete and not log.topics and not log.metadata:
        print(f"albedo-cosim inspect: error: {args.file} is not an MCAP log "
              f"({log.problem or 'nothing readable'})", file=sys.stderr)
        return 2
    state = "complete" if log.complete else f"INCOMPLETE (no summary; {log.problem or 'ended early'})"
    print(f"{args.file}: {state}")
    start = min((t.log_times[0] for t in log.topics.values() if t.log_times), default=None)
    end = max((t.log_times[-1] for t in log.topics.values() if t.log_times), default=None)
    if start is not None:
        from datetime import datetime, timezone
        fmt = lambda ns: datetime.fromtimestamp(ns // 10**9, timezone.utc).strftime(  # noqa: E731
            "%Y-%m-%dT%H:%M:%S") + f".{ns % 10**9 // 10**6:03d}Z"
        print(f"time span: {fmt(start)} .. {fmt(end)} ({(end - start) / 1e9:g} s)")
    print(f"{'topic':16s} {'messages':>9s}  schema")
    for name, topic in sorted(log.topics.items()):
        fields = [k for k in topic.schema.get("properties", {})]
        print(f"{name:16s} {len(topic.messages):9d}  {topic.schema_name} "
              f"({len(fields)} fields)")
    for name, record in log.metadata.items():
        print(f"metadata {name}:")
        for key, value in record.items():
            if key == "scenario":
                print(f"  {key}: {len(value.splitlines())} lines of TOML")
                continue
            text = value if len(value) < 200 else value[:200] + " ..."
            try:
                parsed = json.loads(value)
                if isinstance(parsed, (dict, list)):
                    text = json.dumps(parsed)[:200] + (" ..." if len(json.dumps(parsed)) > 200 else "")
            except ValueError:
                pass
            print(f"  {key}: {text}")
    return 0


def _cmd_plot(args):
    from .runtime.mcapread import read_log

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = read_log(args.file)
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
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


def _cmd_export_ssp(args):
    from pathlib import Path

    from .runtime.scenario import apply_overrides, load
    from .runtime.ssp import export_ssp

    out = Path(args.out)
    if out.exists() and not args.force:
        print(f"albedo-cosim export-ssp: {out} exists; pass --force to overwrite it", file=sys.stderr)
        return 2
    sc = apply_overrides(load(args.scenario, seed=args.seed, stop_time=args.stop_time), args.set)
    export_ssp(sc, out, say=lambda line: print(line, file=sys.stderr))
    print(f"wrote {out} ({len(sc.instances)} components, {out.stat().st_size / 1024:.0f} KiB)")
    return 0


def _cmd_montecarlo(args):
    from .analysis.montecarlo import run_campaign

    progress = _Progress()
    summary = run_campaign(args.scenario, args.runs, args.out, workers=args.workers,
                           scheduler=args.scheduler, master_seed=args.seed,
                           overrides=args.set, stop_time=args.stop_time, keep_mcap=args.mcap,
                           progress=progress)
    progress.done()
    print(f"{summary['scenario']}: {summary['ok']} of {summary['runs']} runs ok, "
          f"{summary['failed']} failed; wrote {args.out}/summary.json")
    for key, value in summary["mean"].items():
        print(f"  mean {key}: {value:.4g}")
    return 0 if summary["failed"] == 0 else 1


def _cmd_reproduce(args):
    from .analysis.reproduce import reproduce

    seeds = tuple(int(v) for v in args.seeds.split(",") if v.strip())
    if args.runs < 1:
        raise ValueError(f"--runs {args.runs}: the Monte Carlo needs at least 1 run")
    report = reproduce(args.out, runs=args.runs, seeds=seeds, workers=args.workers,
                       orbits=args.orbits, say=lambda line: print(line, file=sys.stderr))
    print(f"wrote {report}")
    return 0


def make_parser():
    parser = argparse.ArgumentParser(
        prog="albedo-cosim",
        description="Coarse-sun-sensor albedo co-simulation (FMI 2.0 FMUs on FMPy).")
    from fmus import __version__
    parser.add_argument("--version", action="version", version=f"albedo-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_build(sub)
    _add_run(sub)
    _add_export_ssp(sub)
    _add_montecarlo(sub)
    _add_reproduce(sub)
    _add_scenarios(sub)
    _add_inspect(sub)
    _add_plot(sub)
    _add_sweep(sub)
    _add_data(sub)
    return parser


def _add_build(sub):
    p = sub.add_parser("build", help="build every FMU of the project")
    p.add_argument("--out", default="build/fmus", help="output folder (default: build/fmus)")
    p.add_argument("--constellation", help="CSS constellation TOML file or bundled name "
                   "(paper-6x4, one-per-face; default paper-6x4)")
    p.add_argument("--albedo-map", help="albedo map file or catalogue name to bundle into "
                   "CssAlbedo.fmu (default: none; chosen at run time)")
    _add_fmi_version(p, "build")
    p.set_defaults(func=_cmd_build)


def _add_fmi_version(p, verb):
    p.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help=f"{verb} the project's FMUs as FMI 2.0 (pythonfmu, the default) or FMI 3.0 "
                   "(pythonfmu3) co-simulation FMUs")


def _add_run(sub):
    p = sub.add_parser("run", help="run a scenario and log every signal to MCAP")
    p.add_argument("scenario", help="a scenario file or a built-in name (see 'scenarios')")
    p.add_argument("--out", required=True, help="the MCAP file to write")
    p.add_argument("--stop-time", type=float, help="override the scenario's stop time [s]")
    p.add_argument("--step-size", type=float, help="override the scenario's communication step "
                   "[s]; the stop time must be a whole number of steps")
    p.add_argument("--seed", type=int, help="override the scenario's master seed")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="override a parameter (repeatable); VALUE is read as TOML")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    _add_fmi_version(p, "run")
    p.set_defaults(func=_cmd_run)


def _add_export_ssp(sub):
    p = sub.add_parser("export-ssp", help="export a scenario as an SSP 1.0 archive")
    p.add_argument("scenario")
    p.add_argument("--out", required=True, help="the .ssp file to write")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=_cmd_export_ssp)


def _add_montecarlo(sub):
    p = sub.add_parser("montecarlo", help="a seeded Monte Carlo campaign on Dask (resumable)")
    p.add_argument("scenario")
    p.add_argument("--runs", type=int, required=True)
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:port)")
    p.add_argument("--seed", type=int, default=0, help="master seed of the campaign")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE")
    p.add_argument("--mcap", action="store_true", help="keep each run's MCAP log in OUT/runs/")
    p.add_argument("--out", required=True, help="campaign folder (resumed if it holds this campaign)")
    p.set_defaults(func=_cmd_montecarlo)


def _add_reproduce(sub):
    p = sub.add_parser("reproduce", help="the paper's tables and figures in one command")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--runs", type=int, default=100, help="Monte Carlo runs per case (default 100)")
    p.add_argument("--seeds", default="1,2,3", help="seeds of Tables 4 and 5 (default 1,2,3)")
    p.add_argument("--workers", type=int, default=2, help="Dask worker processes (default 2)")
    p.add_argument("--orbits", type=float, default=3.0, help="orbits in Fig. 17, and of 6000 s in "
                   "the runs on real photodiodes (default 3)")
    p.set_defaults(func=_cmd_reproduce)


def _add_scenarios(sub):
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)


def _add_inspect(sub):
    p = sub.add_parser("inspect", help="topics, counts, time span and metadata of an MCAP log")
    p.add_argument("file")
    p.set_defaults(func=_cmd_inspect)


def _add_plot(sub):
    p = sub.add_parser("plot", help="plot signals of an MCAP log to a PNG")
    p.add_argument("file")
    p.add_argument("--signal", action="append", required=True, metavar="INSTANCE.VAR",
                   help="a signal such as truth.omega_BN_B or css.I[3] (repeatable)")
    p.add_argument("--out", required=True, help="the PNG to write")
    p.set_defaults(func=_cmd_plot)


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="the paper's Scenario 1 sweeps (Fig. 14, Fig. 15)")
    p.add_argument("kind", choices=["altitude", "longitude"])
    p.add_argument("--out", default="results/scenario1", help="output folder")
    p.add_argument("--map-clear", help="clear-sky map (default Earth_ALB_2018_CERES_Clear_1x1.csv)")
    p.add_argument("--map-all", help="all-sky map (default Earth_ALB_2018_CERES_All_1x1.csv)")
    p.add_argument("--lat", type=float, default=0.0, help="altitude sweep: latitude [deg]")
    p.add_argument("--lon", type=float, default=0.0, help="altitude sweep: longitude [deg]")
    p.add_argument("--alt-km", type=float, default=800.0, help="longitude sweep: altitude [km]")
    p.set_defaults(func=_cmd_sweep)


def _add_data(sub):
    p = sub.add_parser("data", help="list or fetch the public albedo maps (SHA-256 pinned)")
    p.add_argument("action", choices=["list", "fetch"])
    p.add_argument("names", nargs="*", help="map names for fetch (see 'data list')")
    p.set_defaults(func=_cmd_data)


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except KeyboardInterrupt:
        print("albedo-cosim: interrupted", file=sys.stderr)
        status = 130
    except BrokenPipeError:                 # e.g. 'albedo-cosim inspect FILE | head'
        status = 0
    except (ValueError, RuntimeError, OSError, KeyError, LookupError) as exc:
        text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"albedo-cosim {args.command}: error: {text}", file=sys.stderr)
        status = 2
    except Exception as exc:                # anything else: one line, and the way out below
        print(f"albedo-cosim {args.command}: error: {type(exc).__name__}: {exc} (set "
              "ALBEDO_COSIM_TRACEBACK=1 for the traceback)", file=sys.stderr)
        if os.environ.get("ALBEDO_COSIM_TRACEBACK") == "1":
            import traceback
            traceback.print_exc()
        status = 2
    sys.stdout.flush()
    sys.stderr.flush()
    # A process that hosted pythonfmu FMUs can abort in the FMU binary's exit-time finalizer
    # (PythonFMU issues #228, #229); everything is written and flushed here, so leave without
    # running it.
    os._exit(status)


if __name__ == "__main__":
    main()
