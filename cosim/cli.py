"""The ``albedo-cosim`` command line."""

import argparse
import os
import sys
import time


def _cmd_build(args):
    from .build import build_all

    t0 = time.perf_counter()
    paths = build_all(args.out)
    for model, path in paths.items():
        print(f"built {path}  ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"{len(paths)} FMUs in {time.perf_counter() - t0:.1f} s")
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
    p.set_defaults(func=_cmd_build)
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
