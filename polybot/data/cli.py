"""`polybot data ...`: the dataset manager on the command line.

    polybot data list    [filters] [--ids]          a table of episodes (or their ids)
    polybot data show    ID                         one episode's metadata, file checked
    polybot data delete  ID [ID ...]                remove episodes (row, then file)
    polybot data fixed   ID [--set 3,10,20 | --add 5 | --remove 5 | --clear]
    polybot data verify  [--quick] [--strict] [--adopt-orphans | --discard-orphans]
    polybot data export  --out FILE.hdf5 [filters] [--cameras ...]   robomimic HDF5
    polybot data counts  [--by COL ...] [filters]
    polybot data sheet   [--out DIR]                a PNG contact sheet per robot

Filters: `--robot`, `--task`, `--variant` (`shared` for the shared task), `--background`,
`--source`, `--success yes|no|any`; each takes one or more values. Names are checked against
the registries, so a typo is an error listing the valid names (exit 2), not an empty table.
Every command takes `--data DIR`, default `$POLYBOT_DATA` or `data/`.

An ID may be any unique prefix of an episode id (`list` shows 12 characters).

Exit codes: 0 success; 1 `verify` found problems; 2 a usage error or a `PolybotError` (unknown
name, no dataset at DIR, no such episode), printed as one line by `polybot.cli.main`.

`verify` exits 1 when a catalog row has no file or a file fails its checksum. Orphan files —
complete, checksum-valid episodes whose catalog row never committed because the writer was
killed in between (see `polybot.data.store`) — are invisible to every reader, so they are
reported as warnings and exit 0 unless `--strict`; `--adopt-orphans` registers them,
`--discard-orphans` deletes them.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from polybot.data.errors import DatasetError, EpisodeNotFoundError
from polybot.data.episode import EpisodeMeta
from polybot.data.store import GROUPABLE_COLUMNS, DatasetStore
from polybot.errors import InvalidArgumentError, UnknownNameError

DATA_ENV = "POLYBOT_DATA"
DEFAULT_DATA = Path("data")
SHORT_ID = 12


# -- shared option helpers ------------------------------------------------------------------------
def add_data_argument(p: argparse.ArgumentParser) -> None:
    """`--data DIR` (default `$POLYBOT_DATA`, else `data/`)."""
    p.add_argument("--data", type=Path, default=None, metavar="DIR", help=f"dataset folder (default: ${DATA_ENV} or {DEFAULT_DATA}/)")


def data_dir(args: argparse.Namespace) -> Path:
    """The dataset folder an argument namespace names."""
    if getattr(args, "data", None) is not None:
        return Path(args.data)
    env = os.environ.get(DATA_ENV)
    return Path(env) if env else DEFAULT_DATA


def open_store(args: argparse.Namespace) -> DatasetStore:
    """The existing dataset at `--data` (a `DatasetError` saying so if there is none)."""
    return DatasetStore(data_dir(args), create=False)


def add_filter_arguments(p: argparse.ArgumentParser, *, success_default: str = "any") -> None:
    g = p.add_argument_group("filters")
    g.add_argument("--robot", nargs="+", metavar="R")
    g.add_argument("--task", nargs="+", metavar="T")
    g.add_argument("--variant", nargs="+", metavar="V", help="S1-S5, or shared")
    g.add_argument("--background", nargs="+", type=int, metavar="B")
    g.add_argument("--source", nargs="+", metavar="S", help="expert, teleop")
    g.add_argument("--success", choices=("yes", "no", "any"), default=success_default, help=f"default: {success_default}")


def filters_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """`DatasetStore.list` filters from the filter options, names checked against the registries."""
    import polybot.robots
    from polybot.data.episode import SOURCES
    from polybot.sim.backgrounds import get_background
    from polybot.sim.tasks import task_names, variant_names

    out: dict[str, Any] = {}
    if args.robot:
        for r in args.robot:
            polybot.robots.get(r)
        out["robot"] = list(args.robot)
    tasks = None
    if args.task:
        tasks = [None if t.lower() == "none" else t for t in args.task]
        for t in tasks:
            if t is not None and t not in task_names():
                raise UnknownNameError("task", t, task_names())
        out["task"] = tasks
    if args.variant:
        variants = [None if v.lower() in ("shared", "none") else v for v in args.variant]
        valid = {v for t in (tasks or task_names()) if t is not None for v in variant_names(t)}
        for v in variants:
            if v not in valid:
                raise UnknownNameError("variant", v, ["shared"] + sorted(x for x in valid if x is not None))
        out["variant"] = variants
    if args.background:
        for b in args.background:
            get_background(b)
        out["background"] = list(args.background)
    if args.source:
        for s in args.source:
            if s not in SOURCES:
                raise UnknownNameError("source", s, SOURCES)
        out["source"] = list(args.source)
    if args.success != "any":
        out["success"] = args.success == "yes"
    return out


def resolve_id(store: DatasetStore, prefix: str) -> str:
    """The episode id that `prefix` is, or is the unique prefix of."""
    if prefix in store:
        return prefix
    matches = [i for i in store.ids() if i.startswith(prefix)] if prefix else []
    if not matches:
        raise EpisodeNotFoundError(prefix, store.root)
    if len(matches) > 1:
        shown = ", ".join(m[:SHORT_ID] for m in matches[:5]) + (" ..." if len(matches) > 5 else "")
        raise InvalidArgumentError(f"episode id prefix {prefix!r} is ambiguous: {len(matches)} episodes match ({shown}); give more characters")
    return matches[0]


def _variant(v: str | None) -> str:
    return v or "shared"


def _parse_indices(text: str) -> list[int]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        return [int(p) for p in parts]
    except ValueError:
        raise InvalidArgumentError(f"fixed states are comma-separated observation indices like 3,10,20; got {text!r}") from None


def format_table(metas: list[EpisodeMeta]) -> str:
    """The `data list` table."""
    head = f"{'id':{SHORT_ID}s}  {'robot':7s} {'task':10s} {'variant':7s} {'bg':>2s} {'seed':>9s} {'source':6s} {'ok':2s} {'len':>4s}  {'fixed':14s} created"
    lines = [head]
    for m in metas:
        fixed = ",".join(str(i) for i in m.fixed_states) or "-"
        lines.append(
            f"{m.id[:SHORT_ID]:{SHORT_ID}s}  {m.robot:7s} {m.task or '-':10s} {_variant(m.variant):7s} {m.background:2d} {m.seed:9d} "
            f"{m.source:6s} {'✓' if m.success else '✗':2s} {m.length:4d}  {fixed:14s} {m.created[:19]}"
        )
    ok = sum(m.success for m in metas)
    lines.append(f"{len(metas)} episodes ({ok} successful, {len(metas) - ok} failed)")
    return "\n".join(lines)


# -- the commands ---------------------------------------------------------------------------------
def _list(args: argparse.Namespace) -> int:
    with open_store(args) as store:
        metas = store.list(**filters_from_args(args))
    if args.ids:
        for m in metas:
            print(m.id)
    else:
        print(format_table(metas))
    return 0


def _show(args: argparse.Namespace) -> int:
    with open_store(args) as store:
        episode_id = resolve_id(store, args.id)
        meta = store.meta(episode_id)
        path = store.episode_path(episode_id)
        try:
            store.get(episode_id)
            check = "ok (arrays validated, checksum matches)"
        except DatasetError as exc:
            check = f"FAILED: {exc}"
    rows: list[tuple[str, Any]] = [
        ("id", meta.id),
        ("robot", meta.robot),
        ("task", meta.task or "-"),
        ("variant", _variant(meta.variant)),
        ("background", meta.background),
        ("seed", meta.seed),
        ("source", meta.source),
        ("success", "yes" if meta.success else "no"),
        ("length", f"{meta.length} steps, {meta.num_observations} observations"),
        ("fixed states", ", ".join(str(i) for i in meta.fixed_states) or "(none)"),
        ("created", meta.created),
        ("image size", f"{meta.image_size}×{meta.image_size}"),
        ("joints", meta.joint_dim),
        ("hz", meta.hz if meta.hz is not None else "-"),
        ("controller", meta.controller or "-"),
        ("checksum", meta.checksum),
        ("file", f"{path} ({path.stat().st_size / 1024:.0f} KiB)" if path.exists() else f"{path} (missing)"),
        ("file check", check),
    ]
    rows += [(f"extra.{k}", v) for k, v in sorted(meta.extra.items())]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:{width}s}  {v}")
    return 0 if check.startswith("ok") else 1


def _delete(args: argparse.Namespace) -> int:
    with open_store(args) as store:
        ids = [resolve_id(store, i) for i in args.id]  # resolve all first: a typo deletes nothing
        for episode_id in dict.fromkeys(ids):
            store.delete(episode_id)
            print(f"deleted {episode_id}")
    return 0


def _fixed(args: argparse.Namespace) -> int:
    with open_store(args) as store:
        episode_id = resolve_id(store, args.id)
        if args.set is not None:
            store.set_fixed_states(episode_id, _parse_indices(args.set))
        elif args.clear:
            store.set_fixed_states(episode_id, [])
        elif args.add is not None:
            for i in _parse_indices(args.add):
                store.mark_fixed_state(episode_id, i)
        elif args.remove is not None:
            for i in _parse_indices(args.remove):
                store.unmark_fixed_state(episode_id, i)
        meta = store.meta(episode_id)
    shown = ", ".join(str(i) for i in meta.fixed_states) or "(none)"
    print(f"fixed states of {episode_id} ({meta.num_observations} observations, 0..{meta.length}): {shown}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    with open_store(args) as store:
        opened = store.open_report
        report = store.verify(checksums=not args.quick)
        adopted: list[str] = []
        discarded: list[Path] = []
        for path in report.orphan_files:
            if args.adopt_orphans:
                adopted.append(store.adopt(path))
            elif args.discard_orphans:
                store.discard_orphan(path)
                discarded.append(path)
        if adopted or discarded:
            report = store.verify(checksums=not args.quick)
    what = "checksums verified" if report.checksums_verified else "existence only"
    print(f"{data_dir(args)}: {report.checked} episodes checked ({what})")
    for p in opened.removed_temp_files:
        print(f"  removed temp file of a dead writer: {p.name}")
    for i in adopted:
        print(f"  adopted orphan episode {i}")
    for p in discarded:
        print(f"  discarded orphan file {p.name}")
    errors = [f"catalog row {i} has no episode file" for i in report.missing_files]
    errors += [f"episode {i} is corrupt: {why}" for i, why in report.corrupt]
    orphans = [f"episode file {p.name} has no catalog row (a writer died before committing it; "
               "--adopt-orphans registers it, --discard-orphans deletes it)" for p in report.orphan_files]
    if report.temp_files:
        print(f"  {len(report.temp_files)} temp files of live writers (normal while a collection runs)")
    for line in errors:
        print(f"  ERROR {line}")
    for line in orphans:
        print(f"  {'ERROR' if args.strict else 'warning'} {line}")
    failed = bool(errors) or (args.strict and bool(orphans))
    if failed:
        n = len(errors) + (len(orphans) if args.strict else 0)
        print(f"polybot data verify: {n} problems in {data_dir(args)}", file=sys.stderr)
        return 1
    print("ok" + (f" ({len(orphans)} orphan files, see above)" if orphans else ""))
    return 0


def _export(args: argparse.Namespace) -> int:
    from polybot.data.export import export_robomimic

    with open_store(args) as store:
        metas = store.list(**filters_from_args(args))
        if not metas:
            raise InvalidArgumentError("no episodes match the filters; nothing to export (see `polybot data list`)")
        path = export_robomimic(metas, args.out, store=store, cameras=args.cameras)
    steps = sum(m.length for m in metas)
    print(f"exported {len(metas)} episodes ({steps} steps, cameras {', '.join(args.cameras)}) to {path} (robomimic HDF5)")
    return 0


def _counts(args: argparse.Namespace) -> int:
    by = tuple(args.by)
    bad = [c for c in by if c not in GROUPABLE_COLUMNS or c == "success"]
    if bad:
        raise UnknownNameError("column", bad[0], [c for c in GROUPABLE_COLUMNS if c != "success"])
    with open_store(args) as store:
        counts = store.counts(by=(*by, "success"), **filters_from_args(args))
    grouped: dict[tuple[Any, ...], list[int]] = {}
    for key, n in counts.items():
        grouped.setdefault(key[:-1], [0, 0])[0 if key[-1] else 1] += n
    rows = {k: grouped[k] for k in sorted(grouped, key=lambda k: tuple(_order(c, v) for c, v in zip(by, k)))}
    widths = [max([len(c)] + [len(_cell(c, k[j])) for k in rows]) for j, c in enumerate(by)]
    print("  ".join(f"{c:{w}s}" for c, w in zip(by, widths)) + f"  {'episodes':>8s} {'success':>8s} {'failed':>7s} {'rate':>5s}")
    for key, (ok, bad_n) in rows.items():
        cells = "  ".join(f"{_cell(c, v):{w}s}" for c, v, w in zip(by, key, widths))
        print(f"{cells}  {ok + bad_n:8d} {ok:8d} {bad_n:7d} {100 * ok / (ok + bad_n):4.0f}%")
    total_ok = sum(v[0] for v in rows.values())
    total = total_ok + sum(v[1] for v in rows.values())
    print(f"total: {total} episodes, {total_ok} successful")
    return 0


def _order(column: str, value: Any) -> tuple[int, Any]:
    """Sort key of a counts cell: robots in registry order, the shared task before S1–S5."""
    import polybot.robots

    if value is None:
        return (-1, "")
    if column == "robot":
        names = polybot.robots.names()
        return (names.index(value), "") if value in names else (len(names), value)
    return (0, value)


def _cell(column: str, value: Any) -> str:
    if column == "variant":
        return _variant(value)
    return "-" if value is None else str(value)


def _sheet(args: argparse.Namespace) -> int:
    from polybot.data.sheet import write_contact_sheets

    out = args.out if args.out is not None else data_dir(args) / "sheets"
    with open_store(args) as store:
        paths = write_contact_sheets(store, out, robots=args.robot)
    if not paths:
        raise InvalidArgumentError(f"the dataset at {data_dir(args)} holds no episodes with a task; nothing to draw")
    for p in paths:
        print(f"contact sheet: {p}")
    return 0


SUBCOMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]] = {}


def _register(name: str, help: str, add: Callable[[argparse.ArgumentParser], None], run: Callable[[argparse.Namespace], int]) -> None:
    SUBCOMMANDS[name] = (help, add, run)


def _list_args(p: argparse.ArgumentParser) -> None:
    add_filter_arguments(p)
    p.add_argument("--ids", action="store_true", help="print full ids only, one per line")


def _id_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("id", metavar="ID", help="episode id (or a unique prefix)")


def _delete_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("id", nargs="+", metavar="ID", help="episode ids (or unique prefixes)")


def _fixed_args(p: argparse.ArgumentParser) -> None:
    _id_arg(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--set", metavar="I,J,...", help="replace the fixed states (observation indices 0..length)")
    g.add_argument("--add", metavar="I[,J...]", help="mark observations as fixed states")
    g.add_argument("--remove", metavar="I[,J...]", help="unmark fixed states")
    g.add_argument("--clear", action="store_true", help="remove every fixed state")


def _verify_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="check that files exist; skip reading and checksums")
    p.add_argument("--strict", action="store_true", help="treat orphan files as problems too (exit 1)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--adopt-orphans", action="store_true", help="register orphan episode files (complete writes whose row never committed)")
    g.add_argument("--discard-orphans", action="store_true", help="delete orphan episode files")


def _export_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, metavar="FILE.hdf5", help="robomimic HDF5 file to write")
    p.add_argument("--cameras", nargs="+", choices=("wrist", "exterior"), default=["wrist", "exterior"])
    add_filter_arguments(p, success_default="yes")


def _counts_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--by", nargs="+", default=["robot", "task", "variant"], metavar="COL",
                   help=f"group by columns from {[c for c in GROUPABLE_COLUMNS if c != 'success']} (default: robot task variant)")
    add_filter_arguments(p)


def _sheet_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="folder for <robot>.png (default: DIR/sheets of --data)")
    p.add_argument("--robot", nargs="+", metavar="R", help="robots to draw (default: every robot in the store)")


_register("list", "list episodes (filters: --robot --task --variant --background --source --success)", _list_args, _list)
_register("show", "show one episode's metadata and check its file", _id_arg, _show)
_register("delete", "delete episodes", _delete_args, _delete)
_register("fixed", "show or edit an episode's fixed states", _fixed_args, _fixed)
_register("verify", "check catalog and files (exit 0 when consistent, 1 with the problems listed)", _verify_args, _verify)
_register("export", "export episodes to a robomimic HDF5 file (successful ones by default)", _export_args, _export)
_register("counts", "episode counts per robot × task × variant (or --by columns)", _counts_args, _counts)
_register("sheet", "write a PNG contact sheet per robot: first frames and a fixed state of each variant", _sheet_args, _sheet)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `polybot data` subcommands."""
    sub = p.add_subparsers(dest="data_command", required=True, metavar="SUBCOMMAND")
    for name, (help, add, run) in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=help, description=help)
        add(sp)
        add_data_argument(sp)
        sp.set_defaults(data_run=run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen `polybot data` subcommand."""
    return args.data_run(args)
