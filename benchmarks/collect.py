"""Demonstrations per minute of `polybot.collect` on 2 workers, and loader frames/s.

Collection: `--episodes` scripted pick_place demonstrations per robot (default 14, so 42 in
all) on background 0, collected with `--workers` worker processes (default 2) into a fresh
temporary store. `demos_per_min` is wall clock from the call to the summary, worker start-up
included (what a user waits for); `demos_per_min_steady` leaves out the start-up: demos after
each worker's first, over the time from the first result to the last.

Loader: `polybot.data.load_arrays` of every collected episode, both cameras and all
low-dimensional keys, three ways (median of `--repeats`): inflating the compressed npz episode
files (just written, so from the OS page cache, no disk seek), from the loader's decoded
on-disk cache (plain .npy files, filled by a first load), and from its in-process cache.
`frames` are step rows, each holding one wrist and one exterior 64×64 image (`images_per_s`
counts those separately). Targets: ≥ 120 demos/min on 2 cores, loader ≥ 20,000 frames/s from
the disk cache.

    python benchmarks/collect.py [--episodes N] [--workers K] [--keep DIR] [--json]
"""

from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser  # noqa: E402

import polybot  # noqa: E402
from polybot.collect import collect, plan_collection  # noqa: E402
from polybot.data import loader  # noqa: E402
from polybot.data.store import DatasetStore  # noqa: E402

DEMO_TARGET_PER_MIN = 120
LOADER_TARGET_FRAMES_PER_S = 20_000


def bench_collect(root: Path, episodes: int, workers: int) -> dict[str, float]:
    plan = plan_collection(polybot.robots.names(), "pick_place", (0,), episodes, seed=0, name="benchmark")
    summary = collect(plan, root, workers=workers, progress=False)
    if summary.errors:
        raise SystemExit(f"collection had errors: {summary.errors[0].error}")
    done = sorted(r.finished_s for r in summary.results)
    n = len(done)
    steady_n = n - min(workers, n)
    steady_s = done[-1] - done[min(workers, n) - 1] if steady_n > 0 else float("nan")
    steps = sum(r.length for r in summary.results)
    return {
        "demos": n,
        "succeeded": summary.succeeded,
        "collect_s": summary.elapsed_s,
        "first_result_s": done[0],
        "demos_per_min": summary.demos_per_min,
        "demos_per_min_steady": 60.0 * steady_n / steady_s if steady_n > 0 else float("nan"),
        "env_steps_per_s": steps / summary.elapsed_s,
    }


def bench_loader(root: Path, repeats: int) -> dict[str, float]:
    """Median load times of every episode, three ways: inflating the compressed episode files,
    from the decoded on-disk cache (filled by a first load), and from the in-process cache."""
    times: dict[str, list[float]] = {"files": [], "disk_cache": [], "memory": []}
    with DatasetStore(root) as store:
        loader.set_cache_limit(2 * 2**30)  # hold the whole benchmark set
        loader.load_arrays(store, None, cameras=("wrist", "exterior"), use_cache=False)  # fills the disk cache
        for _ in range(repeats):
            loader.clear_cache()
            t0 = time.perf_counter()
            files = loader.load_arrays(store, None, cameras=("wrist", "exterior"), use_cache=False, disk_cache=False)
            t1 = time.perf_counter()
            cached = loader.load_arrays(store, None, cameras=("wrist", "exterior"))
            t2 = time.perf_counter()
            memory = loader.load_arrays(store, None, cameras=("wrist", "exterior"))
            t3 = time.perf_counter()
            times["files"].append(t1 - t0)
            times["disk_cache"].append(t2 - t1)
            times["memory"].append(t3 - t2)
        assert (files.images["wrist"] == cached.images["wrist"]).all() and (cached.images["exterior"] == memory.images["exterior"]).all()
        frames = files.num_steps
        loader.set_cache_limit(loader.DEFAULT_CACHE_BYTES)
        loader.clear_cache()
    out: dict[str, float] = {"frames": frames}
    for name, ts in times.items():
        t = statistics.median(ts)
        out[f"load_{name}_s"] = t
        out[f"{name}_frames_per_s"] = frames / t
        out[f"{name}_images_per_s"] = 2 * frames / t
    out["dataset_mib"] = sum(p.stat().st_size for p in (root / "episodes").glob("*.npz")) / 2**20
    out["disk_cache_mib"] = sum(p.stat().st_size for p in (root / loader.DISK_CACHE_DIR).rglob("*.npy")) / 2**20
    return out


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=14, help="demos per robot (default 14: 42 in all)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3, help="loader timings: median of this many (first load, cached load) pairs")
    p.add_argument("--keep", type=Path, default=None, help="collect into this folder and keep it (must not hold a dataset)")
    args = p.parse_args()
    tmp = None
    if args.keep is not None:
        root = args.keep
        if (root / "catalog.sqlite").exists():
            raise SystemExit(f"{root} already holds a dataset; the benchmark needs an empty folder")
    else:
        tmp = Path(tempfile.mkdtemp(prefix="polybot-bench-collect-"))
        root = tmp / "ds"
    try:
        c = bench_collect(root, args.episodes, args.workers)
        ld = bench_loader(root, args.repeats)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"collection: {c['demos']} pick_place demos ({c['succeeded']} successful) on {args.workers} workers")
    print(f"  {'demos/min':>10s} {'steady':>8s} {'start-up s':>10s} {'total s':>8s} {'env steps/s':>11s}   target")
    print(
        f"  {c['demos_per_min']:10.0f} {c['demos_per_min_steady']:8.0f} {c['first_result_s']:10.2f} {c['collect_s']:8.2f} "
        f"{c['env_steps_per_s']:11.0f}   >= {DEMO_TARGET_PER_MIN}/min"
    )
    print(f"loader: {ld['frames']} frames (wrist + exterior 64×64 each, all low-dim keys); {ld['dataset_mib']:.1f} MiB of npz, {ld['disk_cache_mib']:.1f} MiB decoded cache")
    print(f"  {'':22s} {'frames/s':>9s} {'images/s':>9s} {'s':>7s}   target")
    for name, label in (("files", "compressed files"), ("disk_cache", "decoded disk cache"), ("memory", "in-process cache")):
        target = f">= {LOADER_TARGET_FRAMES_PER_S} frames/s" if name == "disk_cache" else ""
        print(f"  {label:22s} {ld[name + '_frames_per_s']:9.0f} {ld[name + '_images_per_s']:9.0f} {ld['load_' + name + '_s']:7.3f}   {target}")
    figures: dict[str, object] = {"machine": machine(), "workers": args.workers, **c, **ld}
    figures["meets_demo_target"] = c["demos_per_min"] >= DEMO_TARGET_PER_MIN
    figures["meets_loader_target"] = ld["disk_cache_frames_per_s"] >= LOADER_TARGET_FRAMES_PER_S
    emit(figures, args.json)


if __name__ == "__main__":
    main()
