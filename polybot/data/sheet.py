"""Contact sheets of a dataset: one PNG per robot, one row per task variant in the store.

Each row shows one episode of that robot × task × variant — the first successful episode that
has fixed states (lowest background, then seed), else the first with fixed states, else the
first — as four labelled tiles: the wrist and exterior first frames (t = 0) and the wrist and
exterior frames at its first fixed state. Images are enlarged without smoothing, so what is
seen is exactly the 64×64 the policy sees. Written by `polybot data sheet`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from polybot.data.episode import EpisodeMeta
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError

TILE_PX = 128
LABEL_W = 190
CAPTION_H = 16
PAD = 4
TITLE_H = 22
BACKGROUND = (24, 24, 28)
TEXT = (230, 230, 230)
DIM = (150, 150, 150)


def choose_episode(metas: list[EpisodeMeta]) -> EpisodeMeta:
    """The episode a sheet row shows (see the module docstring)."""
    def rank(m: EpisodeMeta) -> tuple[int, int, int]:
        return (0 if m.success and m.fixed_states else 1 if m.fixed_states else 2, m.background, m.seed)

    return min(metas, key=rank)


def _variant_order(task: str, variant: str | None) -> tuple[int, str, str]:
    from polybot.sim.tasks import all_variants

    known = [(s.task, s.variant) for s in all_variants()]
    k = known.index((task, variant)) if (task, variant) in known else len(known)
    return (k, task, variant or "")


def robot_rows(store: DatasetStore, robot: str) -> list[tuple[EpisodeMeta, list[tuple[str, np.ndarray]]]]:
    """(episode, labelled frames) for each task variant of `robot` in the store."""
    groups: dict[tuple[str, str | None], list[EpisodeMeta]] = {}
    for m in store.list(robot=robot):
        if m.task is not None:
            groups.setdefault((m.task, m.variant), []).append(m)
    rows = []
    for task, variant in sorted(groups, key=lambda k: _variant_order(*k)):
        meta = choose_episode(groups[(task, variant)])
        arrays = store.read_arrays(meta.id, ["wrist", "exterior", "final_wrist", "final_exterior"])
        frames = [("wrist t=0", arrays["wrist"][0]), ("exterior t=0", arrays["exterior"][0])]
        if meta.fixed_states:
            t = meta.fixed_states[0]
            pick = (lambda cam: arrays[cam][t]) if t < meta.length else (lambda cam: arrays[f"final_{cam}"])
            frames += [(f"wrist fixed t={t}", pick("wrist")), (f"exterior fixed t={t}", pick("exterior"))]
        rows.append((meta, frames))
    return rows


def robot_sheet(store: DatasetStore, robot: str) -> Image.Image | None:
    """The contact sheet of one robot, or None if the store has no task episodes of it."""
    rows = robot_rows(store, robot)
    if not rows:
        return None
    n_cols = 4
    row_h = CAPTION_H + TILE_PX + PAD
    width = PAD + LABEL_W + n_cols * (TILE_PX + PAD)
    height = TITLE_H + PAD + len(rows) * row_h
    sheet = Image.new("RGB", (width, height), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    draw.text((PAD, 5), f"{robot}: first frames and first fixed state of each task variant ({len(store.list(robot=robot))} episodes)", fill=TEXT)
    for r, (meta, frames) in enumerate(rows):
        y = TITLE_H + PAD + r * row_h
        label = [
            f"{meta.task} / {meta.variant or 'shared'}",
            f"background {meta.background}, seed {meta.seed}",
            f"{'success' if meta.success else 'FAILED'}, {meta.length} steps",
            "fixed " + (",".join(str(i) for i in meta.fixed_states) or "none"),
            f"id {meta.id[:12]}",
        ]
        for k, line in enumerate(label):
            draw.text((PAD, y + CAPTION_H + 4 + 14 * k), line, fill=TEXT if k == 0 else DIM)
        for c in range(n_cols):
            x = PAD + LABEL_W + c * (TILE_PX + PAD)
            if c < len(frames):
                caption, img = frames[c]
                sheet.paste(Image.fromarray(np.ascontiguousarray(img)).resize((TILE_PX, TILE_PX), Image.NEAREST), (x, y + CAPTION_H))
            else:
                caption = "no fixed state"
                draw.rectangle((x, y + CAPTION_H, x + TILE_PX - 1, y + CAPTION_H + TILE_PX - 1), outline=DIM)
            draw.text((x + 2, y + 2), caption, fill=TEXT)
    return sheet


def _save_atomic(img: Image.Image, path: Path) -> None:
    """Write a PNG via a temp file in the same folder, fsync, rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            img.save(f, format="PNG")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_contact_sheets(store: DatasetStore, out_dir: Path | str, *, robots: Iterable[str] | None = None) -> list[Path]:
    """Write `<out_dir>/<robot>.png` for each robot (default: every robot in the store).

    Returns:
        The paths written, in robot order.
    """
    import polybot.robots

    present = {m.robot for m in store.list()}
    if robots is None:
        names = [r for r in polybot.robots.names() if r in present] + sorted(present - set(polybot.robots.names()))
    else:
        names = list(dict.fromkeys(robots))
        for r in names:
            polybot.robots.get(r)
            if r not in present:
                raise InvalidArgumentError(f"the dataset at {store.root} holds no episodes of robot {r}; robots present: {sorted(present)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for robot in names:
        img = robot_sheet(store, robot)
        if img is None:
            continue
        path = out_dir / f"{robot}.png"
        _save_atomic(img, path)
        written.append(path)
    return written
