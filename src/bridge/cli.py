"""The ``dembc`` command line: one console script, one subcommand per stage.

Each subcommand lives in ``bridge/commands/<name>.py`` and defines ``HELP`` (one
line), ``add_arguments(parser)`` and ``run(args) -> int``.  Command modules import
their heavy dependencies (numba kernels, scikit-fem) inside ``run`` only, so
``dembc --help`` and light subcommands start fast.

Errors caused by the user's input (a ``ValueError`` or a missing file) are
printed as one line ``dembc <cmd>: error: <message>`` and exit with status 2;
``--traceback`` shows the full traceback instead.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: Subcommands in the order of the pipeline; a module that is missing is skipped.
COMMANDS = ("demo", "shear", "remeasure", "sweep", "triax", "fit", "laws", "layer", "calibrate",
            "pipeline", "report")


def _load(name: str):
    try:
        return importlib.import_module(f"bridge.commands.{name}")
    except ModuleNotFoundError as exc:  # only skip when the command module itself is absent
        if exc.name == f"bridge.commands.{name}":
            return None
        raise


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``dembc <cmd>: error: <message>`` and exit status 2
    (the usage is one ``--help`` away instead of printed above every error)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = _Parser(
        prog="dembc",
        description="DEM of sand against rough walls -> Cosserat FE wall boundary conditions.")
    parser.add_argument("--traceback", action="store_true",
                        help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = {}
    for name in COMMANDS:
        mod = _load(name)
        if mod is None:
            continue
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "__doc__", None),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        modules[name] = mod
    return parser, modules


def main(argv: list[str] | None = None) -> int:
    parser, modules = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:              # --help, or a one-line usage error (exit 2)
        return exc.code if isinstance(exc.code, int) else 2
    if not args.command:
        parser.print_help()
        return 2
    try:
        return int(modules[args.command].run(args) or 0)
    except (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        if args.traceback:
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"dembc {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"dembc {args.command}: interrupted (rerun with --resume where supported)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
