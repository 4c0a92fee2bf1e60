"""Training and inference speed of the paper's encoder on this machine (CPU).

BC updates/s and contrastive (triplet) updates/s at batch 64, each with and without
`channels_last`, on all cores; and the latency of one policy step (one 64×64 wrist frame →
action) on one thread. The real update paths of `polybot.learn.train` are timed on a small
synthetic dataset (the timing does not depend on the data's content). Medians (and best) of
`--windows` timed windows.

    python benchmarks/train.py [--updates N] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser  # noqa: E402


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=60, help="timed BC updates per memory format (contrastive: half)")
    p.add_argument("--windows", type=int, default=3)
    args = p.parse_args()
    from polybot.learn.train import measure_update_rates

    r = measure_update_rates(updates=args.updates, windows=args.windows)
    print(f"batch {r['batch_size']}, {r['num_threads']} training threads, {r.get('inference_threads')} inference thread(s)")
    print(f"{'':22s} {'channels_last':>16s} {'contiguous':>14s}   target")
    for key, label, target in (("bc_updates_per_s", "BC updates/s", ">= 45"), ("contrastive_updates_per_s", "contrastive updates/s", ">= 10")):
        cl, co = r[key]["channels_last"], r[key]["contiguous"]
        print(f"{label:22s} {cl['median']:8.1f} ({cl['best']:5.1f}) {co['median']:7.1f} ({co['best']:5.1f})   {target}")
    inf = r["inference_ms"]
    print(f"inference ms/step       p50 {inf['p50']:.3f}  p99 {inf['p99']:.3f}   target p99 <= 2")
    emit({"machine": machine(), **r}, args.json)


if __name__ == "__main__":
    main()
