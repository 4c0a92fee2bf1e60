"""Cost of one 64×64 camera frame in a robot scene, at MuJoCo's default visual quality and at
the project's settings (shadows off, 8 slices / 4 stacks for curved primitives, box floor).

    python benchmarks/render.py [--frames N] [--json]
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser, pin_to_one_core  # noqa: E402

import mujoco  # noqa: E402

import polybot  # noqa: E402
from polybot.sim.scene import scene_mjcf, block_prop  # noqa: E402
from polybot.sim.workcell import WORKCELLS  # noqa: E402


def default_quality(xml: str) -> str:
    """The same scene with MuJoCo's default quality settings and a plane floor."""
    xml = re.sub(r"<quality [^>]*/>", "", xml)
    return re.sub(r'<geom name="floor" type="box" size="3 3 0.01" pos="0 0 -0.76"', '<geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75"', xml)


def frame_ms(xml: str, frames: int) -> float:
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, 64, 64)
    cams = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, n) for n in ("wrist_cam", "exterior_cam")]
    for cam in cams:
        renderer.update_scene(data, camera=cam)
        renderer.render()
    t0 = time.perf_counter()
    for k in range(frames):
        renderer.update_scene(data, camera=cams[k % 2])
        renderer.render()
    renderer.close()
    return 1e3 * (time.perf_counter() - t0) / frames


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=400)
    args = p.parse_args()
    pin_to_one_core()
    figures: dict[str, object] = {"machine": machine()}
    print(f"{'robot':8s} {'default ms':>11s} {'project ms':>11s} {'speed-up':>9s}")
    for robot in polybot.robots.names():
        xml = scene_mjcf(polybot.robots.get(robot), WORKCELLS.get(robot), [block_prop()])
        ours, default = frame_ms(xml, args.frames), frame_ms(default_quality(xml), args.frames)
        print(f"{robot:8s} {default:11.3f} {ours:11.3f} {default / ours:8.1f}×")
        figures.update({f"{robot}_default_ms": round(default, 4), f"{robot}_project_ms": round(ours, 4)})
    emit(figures, args.json)


if __name__ == "__main__":
    main()
