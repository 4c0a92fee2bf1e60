"""The `polybot` command. Subcommands are registered in `COMMANDS`; each adds its arguments
and runs with the parsed namespace. A `PolybotError` becomes a one-line message and exit 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from polybot.errors import PolybotError


@dataclass(frozen=True)
class Command:
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("data/demo/contact_sheet.png"), help="where to write the PNG contact sheet")


def _demo_run(args: argparse.Namespace) -> int:
    from polybot.demo import format_summary, run_demo

    summaries = run_demo(args.out)
    print(format_summary(summaries))
    print(f"contact sheet: {args.out}")
    return 0


def _collect_args(p: argparse.ArgumentParser) -> None:
    from polybot.collect import add_cli_arguments

    add_cli_arguments(p)


def _collect_run(args: argparse.Namespace) -> int:
    from polybot.collect import run_cli

    return run_cli(args)


def _data_args(p: argparse.ArgumentParser) -> None:
    from polybot.data.cli import add_arguments

    add_arguments(p)


def _data_run(args: argparse.Namespace) -> int:
    from polybot.data.cli import run

    return run(args)


def _reproduce_args(p: argparse.ArgumentParser) -> None:
    from polybot.data.cli import add_data_argument
    from polybot.evaluate.grid import GRIDS

    p.add_argument("--preset", choices=sorted(GRIDS), default="quick", help="quick: every method on a reduced grid; paper: the full protocol")
    p.add_argument("--out", type=Path, default=None, help="where tables/ is written (default: the runs folder)")
    p.add_argument("--workers", type=int, default=None, help="collection worker processes (default: one per CPU)")
    add_data_argument(p)


def _reproduce_run(args: argparse.Namespace) -> int:
    from polybot.data.cli import data_dir
    from polybot.evaluate.reproduce import reproduce

    summary = reproduce(args.preset, data_dir(args), args.out, workers=args.workers)
    for table, paths in summary.tables.items():
        print(f"{table}: " + ", ".join(str(p) for p in paths))
    print(f"grid {summary.grid}: collection {summary.collect_s:.0f} s, training and evaluation {summary.grid_s:.0f} s; runs in {summary.runs_dir}")
    return 0


COMMANDS: dict[str, Command] = {
    "demo": Command("build all three robots, run a scripted motion, write a contact sheet", _demo_args, _demo_run),
    "collect": Command("collect scripted demonstrations into a dataset (resumable; --preset quick|paper)", _collect_args, _collect_run),
    "data": Command("the dataset manager: list, show, delete, fixed, verify, export, counts, sheet", _data_args, _data_run),
    "reproduce": Command("collect, train and evaluate a grid of methods; write the paper's tables", _reproduce_args, _reproduce_run),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="polybot", description="Polybot lab console")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, cmd in COMMANDS.items():
        cmd.add_arguments(sub.add_parser(name, help=cmd.help, description=cmd.help))
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command].run(args)
    except PolybotError as err:
        print(f"polybot {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
