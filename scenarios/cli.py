"""The ``adtrack`` command line: one entry point, one sub-command per module.

Each sub-command lives in the module that owns its work and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable
taking the parsed namespace and returning the process exit code). The command line
is the application, so it lives in ``scenarios`` and imports the tracker library's
commands (``adtrack.commands``, ``adtrack.eval.cli``) downwards. The console script
``adtrack`` runs :func:`main`; so does ``python -m scenarios.cli``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from adtrack.arguments import EXIT_INTERRUPTED
from adtrack.errors import InputError

#: Modules that contribute sub-commands, in the order ``adtrack --help`` lists them.
COMMAND_MODULES = (
    "adtrack.commands",
    "adtrack.eval.cli",
    "scenarios.runner",
    "scenarios.sweep",
    "scenarios.export",
)


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="adtrack",
        description="Night-flight UAV tracking testbed: ADTrack tracker, evaluation, simulation.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code (0 on success)."""
    try:
        parser = build_parser()
    except KeyboardInterrupt:
        print("adtrack: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        # Commands clean up on the way out (staged folders removed, pools stopped); a
        # command that can report partial work (bench, sweep) catches Ctrl-C itself.
        print(f"adtrack {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (InputError, OSError) as exc:
        # bad input (adtrack.errors) or a file the system refuses: one line, exit 2;
        # any other exception is a bug and keeps its traceback
        print(f"adtrack {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
