"""The ``albedo-cosim`` command line."""

import argparse
import os
import sys
import time


def _cmd_build(args):
    from .build import build_all

    t0 = time.perf_counter()
    paths = build_all(args.out, args.constellation, args.albedo_map)
    for model, path in paths.items():
        print(f"built {path}  ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"{len(paths)} FMUs in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_sweep(args):
    from . import sweeps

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
    for name in args.names:
        path = data.fetch(name)
        print(f"{name}: {path} (SHA-256 verified)")
    return 0


def make_parser():
    parser = argparse.ArgumentParser(
        prog="albedo-cosim",
        description="Coarse-sun-sensor albedo co-simulation (FMI 2.0 FMUs on FMPy).")
    from fmus import __version__
    parser.add_argument("--version", action="version", version=f"albedo-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build every FMU of the project")
    p.add_argument("--out", default="build/fmus", help="output folder (default: build/fmus)")
    p.add_argument("--constellation", help="CSS constellation TOML file or bundled name "
                   "(paper-6x4, one-per-face; default paper-6x4)")
    p.add_argument("--albedo-map", help="albedo map file or catalogue name to bundle into "
                   "CssAlbedo.fmu (default: none; chosen at run time)")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser("sweep", help="the paper's Scenario 1 sweeps (Fig. 14, Fig. 15)")
    p.add_argument("kind", choices=["altitude", "longitude"])
    p.add_argument("--out", default="results/scenario1", help="output folder")
    p.add_argument("--map-clear", help="clear-sky map (default Earth_ALB_2018_CERES_Clear_1x1.csv)")
    p.add_argument("--map-all", help="all-sky map (default Earth_ALB_2018_CERES_All_1x1.csv)")
    p.add_argument("--lat", type=float, default=0.0, help="altitude sweep: latitude [deg]")
    p.add_argument("--lon", type=float, default=0.0, help="altitude sweep: longitude [deg]")
    p.add_argument("--alt-km", type=float, default=800.0, help="longitude sweep: altitude [km]")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("data", help="list or fetch the public albedo maps (SHA-256 pinned)")
    p.add_argument("action", choices=["list", "fetch"])
    p.add_argument("names", nargs="*", help="map names for fetch (see 'data list')")
    p.set_defaults(func=_cmd_data)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except KeyboardInterrupt:
        print("albedo-cosim: interrupted", file=sys.stderr)
        status = 130
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"albedo-cosim {args.command}: error: {exc}", file=sys.stderr)
        status = 2
    sys.stdout.flush()
    sys.stderr.flush()
    # A process that hosted pythonfmu FMUs can abort in the FMU binary's exit-time finalizer
    # (FMI-NOTES.md); everything is written and flushed here, so leave without running it.
    os._exit(status)


if __name__ == "__main__":
    main()
