"""Three procedural backgrounds per workcell: wallpaper, table top and lighting.

The paper collects every task over three scenes "with cups, plates, and wallpapers with
intricate patterns" and lighting changes. Here each background is data (`BackgroundSpec`): a
wallpaper pattern generator, a table-top pattern, and light levels. Patterns are pure numpy
functions of a seed, written into the compiled model's texture memory before any renderer is
made (MJCF cannot carry pixel data inline, and nothing is read from disk).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from polybot.registry import Registry

TEXTURE_PX = 128
WALL_TEXTURE, TABLE_TEXTURE = "wall_tex", "table_tex"


def _grid(px: int) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:px, 0:px] / px
    return u, v


def _mix(a: tuple[float, ...], b: tuple[float, ...], t: np.ndarray) -> np.ndarray:
    return (np.asarray(a) * (1 - t[..., None]) + np.asarray(b) * t[..., None]) * 255


def damask(px: int, seed: int) -> np.ndarray:
    """Interfering rosettes, like a damask wallpaper (tiles seamlessly)."""
    u, v = _grid(px)
    rng = np.random.default_rng(seed)
    k = rng.integers(3, 6)
    f = np.cos(2 * np.pi * k * u) * np.cos(2 * np.pi * k * v) + 0.6 * np.cos(2 * np.pi * 2 * k * (u + v)) * np.sin(2 * np.pi * k * (u - v))
    return _mix((0.55, 0.12, 0.18), (0.93, 0.8, 0.55), (np.tanh(2.5 * f) + 1) / 2)


def trellis(px: int, seed: int) -> np.ndarray:
    """A diamond trellis with small flowers at the crossings."""
    u, v = _grid(px)
    rng = np.random.default_rng(seed)
    n = rng.integers(4, 7)
    a, b = np.abs(((u + v) * n) % 1 - 0.5), np.abs(((u - v) * n) % 1 - 0.5)
    lines = np.minimum(a, b) < 0.06
    cu, cv = (u * n) % 1 - 0.5, (v * n) % 1 - 0.5
    flowers = (cu**2 + cv**2) < 0.02 + 0.015 * np.cos(5 * np.arctan2(cv, cu))
    t = np.where(lines, 1.0, 0.0)
    img = _mix((0.78, 0.86, 0.8), (0.2, 0.38, 0.3), t)
    img[flowers] = np.array([0.95, 0.75, 0.2]) * 255
    return img


def stripes(px: int, seed: int) -> np.ndarray:
    """Regency stripes with a dotted band."""
    u, v = _grid(px)
    rng = np.random.default_rng(seed)
    n = rng.integers(5, 9)
    band = (u * n) % 1
    t = ((band < 0.35) | ((band > 0.5) & (band < 0.56))).astype(float)
    img = _mix((0.9, 0.9, 0.95), (0.2, 0.25, 0.55), t)
    dots = ((band > 0.7) & (band < 0.86)) & ((((v * n * 3) % 1) - 0.5) ** 2 + ((band - 0.78) * 6) ** 2 < 0.06)
    img[dots] = np.array([0.75, 0.15, 0.2]) * 255
    return img


def wood(px: int, seed: int) -> np.ndarray:
    """Wood grain for table tops."""
    u, v = _grid(px)
    rng = np.random.default_rng(seed)
    rings = np.sin(2 * np.pi * (12 * u + 0.8 * np.sin(2 * np.pi * (v + rng.uniform()))))
    return _mix((0.42, 0.28, 0.16), (0.66, 0.5, 0.33), (rings + 1) / 2)


def speckle(px: int, seed: int) -> np.ndarray:
    """A grey laminate with fine speckles."""
    rng = np.random.default_rng(seed)
    noise = rng.random((px, px))
    return _mix((0.5, 0.5, 0.52), (0.7, 0.7, 0.72), (noise > 0.7) * 0.6 + 0.2 * noise)


def checks(px: int, seed: int) -> np.ndarray:
    """A tablecloth of small checks."""
    u, v = _grid(px)
    n = 8 + np.random.default_rng(seed).integers(0, 4)
    t = (((u * n).astype(int) + (v * n).astype(int)) % 2).astype(float) * 0.7
    return _mix((0.92, 0.9, 0.82), (0.35, 0.55, 0.75), t)


Pattern = Callable[[int, int], np.ndarray]


@dataclass(frozen=True)
class BackgroundSpec:
    """One scene look: wallpaper, table top, light intensity (0–1) and light direction."""

    name: str
    wallpaper: Pattern
    table: Pattern
    light: float
    light_dir: tuple[float, float, float]


BACKGROUNDS: Registry[BackgroundSpec] = Registry("background")
BACKGROUNDS.register("0", BackgroundSpec("damask, wood, warm light", damask, wood, 0.6, (-0.2, 0.3, -1.0)))
BACKGROUNDS.register("1", BackgroundSpec("trellis, laminate, bright", trellis, speckle, 0.75, (0.3, -0.2, -1.0)))
BACKGROUNDS.register("2", BackgroundSpec("stripes, tablecloth, dim", stripes, checks, 0.45, (0.0, 0.5, -0.8)))


def background_indices() -> list[int]:
    return [int(k) for k in BACKGROUNDS.names()]


def get_background(index: int) -> BackgroundSpec:
    """Background by index; an unknown one raises an error listing the valid indices."""
    return BACKGROUNDS.get(str(index))


def apply_background(model: mujoco.MjModel, index: int, seed: int = 0) -> None:
    """Paint the wallpaper and table textures and set the lights. Call before rendering."""
    spec = get_background(index)
    for tex_name, pattern, salt in ((WALL_TEXTURE, spec.wallpaper, 1), (TABLE_TEXTURE, spec.table, 2)):
        tex = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, tex_name)
        w, h, c = model.tex_width[tex], model.tex_height[tex], model.tex_nchannel[tex]
        img = np.clip(pattern(w, seed * 10 + salt), 0, 255).astype(np.uint8)
        if c == 4:
            img = np.concatenate([img, np.full((h, w, 1), 255, np.uint8)], axis=-1)
        adr = model.tex_adr[tex]
        model.tex_data[adr : adr + w * h * c] = img.reshape(-1)
    light = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "key")
    model.light_diffuse[light] = spec.light
    d = np.asarray(spec.light_dir, float)
    model.light_dir[light] = d / np.linalg.norm(d)
