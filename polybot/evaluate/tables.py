"""The paper's four tables from our cells' metrics, ours beside the paper's.

    <runs_dir>/*/metrics.json ──► build_tables ──► {main, zero_shot, contrastive_ablation,
                                                    blocking_ablation}: lists of cells
                              ──► write_tables ──► <out>/tables/<name>.json / .csv / .md (+ .png)

A table is data (`TableSpec`: which setting and which methods). Each cell lists robot, scenario,
method, our success rate (seeds pooled: k and n summed), its Wilson 95% interval, the number of
evaluation episodes and seeds, and the paper's number. Every cell of the paper's table is
listed; one we have not run has `success_rate` None and `episodes` 0.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from polybot.evaluate.grid import read_metrics, write_json_atomic
from polybot.evaluate.methods import METHODS, ROBOTS
from polybot.evaluate.paper_tables import PAPER, PAPER_EPISODES, SCENARIO_ORDER, paper_value
from polybot.evaluate.stats import wilson_interval


@dataclass(frozen=True)
class TableSpec:
    name: str
    title: str
    setting: str
    methods: tuple[str, ...]


TABLES: Final = (
    TableSpec("main", "Few-shot multi-robot transfer (Table 1)", "few_shot", ("polybot", "naive_multi_robot", "single_robot")),
    TableSpec("zero_shot", "Zero-shot transfer (Table 2)", "zero_shot", ("polybot", "contrastive_blocking")),
    TableSpec("contrastive_ablation", "Ablation: with vs without contrastive pretraining (Table 3)", "few_shot", ("polybot", "no_contrastive")),
    TableSpec("blocking_ablation", "Ablation: multi-head vs contrastive + blocking (Table 4)", "few_shot", ("polybot", "contrastive_blocking")),
)
FORMATS: Final = ("json", "csv", "md")
CSV_FIELDS: Final = ("robot", "scenario", "method", "label", "success_rate", "interval_low", "interval_high", "k", "episodes", "seeds", "paper", "paper_episodes")


def build_tables(metrics: Iterable[Mapping[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Cells of the four tables from cell metrics (as `read_metrics` returns them)."""
    pooled: dict[tuple[str, str, str, str], dict[str, int]] = {}
    for m in metrics:
        key = (m["setting"], m["robot"], m["method"], m["scenario"])
        acc = pooled.setdefault(key, {"k": 0, "n": 0, "seeds": 0})
        acc["k"] += int(m["k"])
        acc["n"] += int(m["n"])
        acc["seeds"] += 1
    out: dict[str, list[dict[str, Any]]] = {}
    for spec in TABLES:
        cells = []
        for robot in _robot_order():
            for method in spec.methods:
                for scenario in SCENARIO_ORDER:
                    acc = pooled.get((spec.setting, robot, method, scenario))
                    k, n = (acc["k"], acc["n"]) if acc else (0, 0)
                    cells.append(
                        {
                            "robot": robot,
                            "scenario": scenario,
                            "method": method,
                            "label": METHODS[method].label,
                            "success_rate": (k / n) if n else None,
                            "interval": list(wilson_interval(k, n)) if n else None,
                            "k": k,
                            "episodes": n,
                            "seeds": acc["seeds"] if acc else 0,
                            "paper": paper_value(spec.name, robot, method, scenario),
                            "paper_episodes": PAPER_EPISODES,
                        }
                    )
        out[spec.name] = cells
    return out


def _robot_order() -> tuple[str, ...]:
    return ("franka", "sawyer", "widowx") if set(ROBOTS) == {"franka", "sawyer", "widowx"} else tuple(ROBOTS)


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f}"


def to_csv(cells: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, lineterminator="\n")
    w.writeheader()
    for c in cells:
        iv = c["interval"] or [None, None]
        w.writerow({**{f: c.get(f) for f in CSV_FIELDS if f not in ("interval_low", "interval_high")}, "interval_low": iv[0], "interval_high": iv[1]})
    return buf.getvalue()


def to_markdown(spec: TableSpec, cells: list[dict[str, Any]]) -> str:
    """Rows robot × method, columns S1–S5; each entry "ours [low, high] (n) · paper"."""
    lines = [f"### {spec.title}", "", "Each entry: ours [Wilson 95%] (episodes) · paper. — : not run.", ""]
    lines.append("| Robot | Method | " + " | ".join(SCENARIO_ORDER) + " |")
    lines.append("|---|---|" + "---|" * len(SCENARIO_ORDER))
    by = {(c["robot"], c["method"], c["scenario"]): c for c in cells}
    for robot in _robot_order():
        for method in spec.methods:
            entries = []
            for s in SCENARIO_ORDER:
                c = by[(robot, method, s)]
                ours = "—" if c["success_rate"] is None else f"{c['success_rate']:.2f} [{c['interval'][0]:.2f}, {c['interval'][1]:.2f}] ({c['episodes']})"
                entries.append(f"{ours} · {_fmt(c['paper'])}")
            lines.append(f"| {robot} | {METHODS[method].label} | " + " | ".join(entries) + " |")
    return "\n".join(lines) + "\n"


def write_heatmap(spec: TableSpec, cells: list[dict[str, Any]], path: Path) -> Path:
    """Two heatmaps side by side (ours, paper): rows robot × method, columns S1–S5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = [(r, m) for r in _robot_order() for m in spec.methods]
    by = {(c["robot"], c["method"], c["scenario"]): c for c in cells}
    fig, axes = plt.subplots(1, 2, figsize=(10, 0.45 * len(rows) + 1.5), constrained_layout=True)
    for ax, key, title in ((axes[0], "success_rate", "ours"), (axes[1], "paper", "paper")):
        grid = np.array([[np.nan if by[(r, m, s)][key] is None else by[(r, m, s)][key] for s in SCENARIO_ORDER] for r, m in rows], dtype=float)
        ax.imshow(np.ma.masked_invalid(grid), vmin=0, vmax=1, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(SCENARIO_ORDER)), SCENARIO_ORDER)
        ax.set_yticks(range(len(rows)), [f"{r} · {METHODS[m].label}" for r, m in rows], fontsize=7)
        ax.set_title(f"{spec.title.split(' (')[0]}: {title}", fontsize=8)
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                ax.text(j, i, "—" if np.isnan(grid[i, j]) else f"{grid[i, j]:.1f}", ha="center", va="center", fontsize=7, color="w")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_tables(tables: Mapping[str, list[dict[str, Any]]], out_dir: str | os.PathLike[str], *, heatmaps: bool = True) -> dict[str, list[Path]]:
    """Write each table to `<out_dir>/tables/<name>.{json,csv,md}` (and `.png` with heatmaps)."""
    folder = Path(out_dir) / "tables"
    folder.mkdir(parents=True, exist_ok=True)
    written: dict[str, list[Path]] = {}
    specs = {s.name: s for s in TABLES}
    for name, cells in tables.items():
        spec = specs[name]
        paths = [write_json_atomic(folder / f"{name}.json", {"table": name, "title": spec.title, "setting": spec.setting, "cells": cells})]
        for ext, text in (("csv", to_csv(cells)), ("md", to_markdown(spec, cells))):
            p = folder / f"{name}.{ext}"
            tmp = p.with_suffix(p.suffix + ".tmp")
            tmp.write_text(text)
            os.replace(tmp, p)
            paths.append(p)
        if heatmaps:
            paths.append(write_heatmap(spec, cells, folder / f"{name}.png"))
        written[name] = paths
    return written


def tables_from_runs(runs_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str], *, heatmaps: bool = True) -> dict[str, list[Path]]:
    """`read_metrics` → `build_tables` → `write_tables`."""
    return write_tables(build_tables(read_metrics(runs_dir)), out_dir, heatmaps=heatmaps)


def paper_tables_json() -> str:
    """The paper's numbers alone, as JSON (for the console)."""
    return json.dumps({t: [{"robot": r, "method": m, "values": dict(zip(SCENARIO_ORDER, v))} for (r, m), v in rows.items()] for t, rows in PAPER.items()}, indent=1)
