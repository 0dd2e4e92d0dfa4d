"""The `mortar` command: one entry point; each package registers its own subcommands."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from planner.fields import InputError

# Each module has register(subparsers); a subcommand's handler returns the exit code.
COMMAND_MODULES = ("planner.cli", "bench.cli", "sitl_mock.cli", "executive.cli",
                   "executive.keys", "mortar.agent", "executive.view.cli")


def _available(module: str) -> bool:
    """True if `module` (and its package) can be found without importing it."""
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mortar",
        description="Plan, simulate and fly a robot team that builds a brick wall "
                    "(MBZIRC 2020 Challenge 2).")
    from mortar import __version__
    parser.add_argument("--version", action="version", version=f"mortar {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        if not _available(name):
            continue
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except InputError as exc:
        for problem in exc.problems:
            print(f"error: {problem}", file=sys.stderr)
        n = len(exc.problems)
        print(f"{n} problem{'s' if n != 1 else ''} found", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
