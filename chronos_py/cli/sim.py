"""chronos-sim: the paper's analysis and numerical studies.

    chronos-sim theorem --json --omega1 4.6 --omega2 3.4 --c 0.5

Each subcommand lives in its own module exposing ``add_parser(subparsers)``; the module list is
``SUBCOMMAND_MODULES``. A subcommand's ``run(args)`` returns the process exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMAND_MODULES: list[str] = [
    "chronos_py.studies.theorem_cli",
    "chronos_py.studies.evaluate_policy",
    "chronos_py.studies.robustness",
    "chronos_py.studies.literature_table",
    "chronos_py.studies.frequency_sweep",
    "chronos_py.studies.degree",
    "chronos_py.studies.delay",
    "chronos_py.studies.networked_delay",
    "chronos_py.studies.all_cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="chronos-sim", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="<study>")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"chronos-sim {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
