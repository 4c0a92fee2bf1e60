"""The paper's tasks and variants: objects, start layouts, subtask events, success predicates.

    pick_place   shared: a marker into the white container
      S1         a distractor on the table            (scene generalisation)
      S2         a banana instead of the marker       (scene generalisation)
      S3         a pen into a cup, upright            (task generalisation: needs a pitch the
                                                       shared data never shows)
    shelf        shared: a book from its holder into the shelf's top compartment (a 90° turn)
      S4         the holder reversed                  (scene generalisation: same motion)
      S5         into the new lower compartment       (task generalisation)

A task is data (`VariantSpec`) plus one class per family that knows its objects' geometry.
Layouts are world-frame `(x, y, yaw)` per placed object. Each variant has 10 fixed evaluation
layouts, generated from a seed and stored in `eval_layouts.json` beside this module (see
`write_eval_layouts`), the same for every robot and method. Events are checked after every
step; the first step at which each becomes true is a *fixed state* of the episode.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from polybot.control.rotations import euler_to_quat, quat_to_mat
from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.registry import Registry
from polybot.sim import objects as ob
from polybot.sim.scene import block_prop

Layout = dict[str, tuple[float, float, float]]
EVAL_LAYOUTS_FILE = Path(__file__).with_name("eval_layouts.json")
EVAL_LAYOUT_SEED = 20231106  # CoRL 2023; changing it changes every evaluation table
N_EVAL_LAYOUTS = 10
LIFT_FOR_GRASP_M = 0.03


@dataclass(frozen=True)
class VariantSpec:
    """One task variant.

    Args:
        task: family name.
        variant: None for the shared task, else "S1"…"S5".
        description: what changes.
        item: the object that is carried ("marker", "banana", "pen", "book").
        target: where it goes ("container", "cup", "shelf_top", "shelf_low").
        distractor: whether a distractor stands on the table.
        holder_reversed: the book holder turned round (S4).
        generalisation: "shared", "scene" or "task".
    """

    task: str
    variant: str | None
    description: str
    item: str
    target: str
    distractor: bool = False
    holder_reversed: bool = False
    generalisation: str = "shared"

    @property
    def key(self) -> str:
        return self.variant or "shared"


@dataclass
class SceneObjects:
    """Model ids of a task's objects, resolved once per compiled scene."""

    item_body: int
    item_qpos: int
    item_geoms: frozenset[int]
    fixtures: dict[str, int]  # fixture name → mocap index
    left_finger_geoms: frozenset[int]
    right_finger_geoms: frozenset[int]
    free_qpos: dict[str, int] = field(default_factory=dict)


def _geoms_of(model: mujoco.MjModel, body: int) -> frozenset[int]:
    return frozenset(int(g) for g in np.flatnonzero(model.geom_bodyid == body))


def _body(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


class Task:
    """A task variant in a compiled scene: placing objects, checking events and success."""

    events: tuple[str, ...] = ("grasped", "placed")

    def __init__(self, spec: VariantSpec) -> None:
        self.spec = spec
        self.ids: SceneObjects | None = None

    # -- construction --------------------------------------------------------------------------
    def props(self) -> list[ET.Element]:
        """MJCF bodies of the task's objects."""
        raise NotImplementedError

    def bind(self, model: mujoco.MjModel) -> None:
        """Resolve object ids in a compiled scene."""
        item = _body(model, self.spec.item)
        fixtures = {}
        for name in self.fixture_names():
            fixtures[name] = int(model.body_mocapid[_body(model, name)])
        free = {}
        for name in self.free_names():
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_free")
            free[name] = int(model.jnt_qposadr[j])
        self.ids = SceneObjects(
            item_body=item,
            item_qpos=free[self.spec.item],
            item_geoms=_geoms_of(model, item),
            fixtures=fixtures,
            left_finger_geoms=_geoms_of(model, _body(model, "finger_left")),
            right_finger_geoms=_geoms_of(model, _body(model, "finger_right")),
            free_qpos=free,
        )

    def free_names(self) -> list[str]:
        return [self.spec.item] + (["distractor"] if self.spec.distractor else [])

    def fixture_names(self) -> list[str]:
        raise NotImplementedError

    # -- layouts --------------------------------------------------------------------------------
    def sample_layout(self, rng: np.random.Generator) -> Layout:
        raise NotImplementedError

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, layout: Layout) -> None:
        """Put every object where the layout says (world frame)."""
        assert self.ids is not None
        for name, mocap in self.ids.fixtures.items():
            x, y, yaw = layout[name]
            data.mocap_pos[mocap] = [x, y, 0.0]
            data.mocap_quat[mocap] = euler_to_quat([0.0, 0.0, yaw])
        for name, adr in self.ids.free_qpos.items():
            x, y, yaw = layout[name]
            data.qpos[adr : adr + 3] = [x, y, self.rest_height(name)]
            data.qpos[adr + 3 : adr + 7] = euler_to_quat([0.0, 0.0, yaw])

    def rest_height(self, name: str) -> float:
        """Height of a free object's origin when it rests at its start."""
        return {"marker": ob.MARKER_RADIUS, "banana": 0.016, "pen": ob.PEN_RADIUS, "distractor": 0.035, "block": 0.02}.get(name, 0.0)

    # -- state ------------------------------------------------------------------------------------
    def item_pose(self, data: mujoco.MjData) -> np.ndarray:
        """World pose `x y z qw qx qy qz` of the carried object."""
        assert self.ids is not None
        adr = self.ids.item_qpos
        return data.qpos[adr : adr + 7].copy()

    def item_lowest_point(self, data: mujoco.MjData) -> np.ndarray:
        """World position of the lower end of the carried item's long (local x) axis."""
        pose = self.item_pose(data)
        axis = quat_to_mat(pose[3:])[:, 0] * self.item_half_length()
        ends = (pose[:3] + axis, pose[:3] - axis)
        return ends[0] if ends[0][2] < ends[1][2] else ends[1]

    def item_half_length(self) -> float:
        return {"pen": ob.PEN_HALF_LENGTH, "marker": ob.MARKER_HALF_LENGTH}.get(self.spec.item, 0.0)

    def fixture_pose(self, data: mujoco.MjData, name: str) -> tuple[np.ndarray, float]:
        """World position and yaw of a fixture."""
        assert self.ids is not None
        m = self.ids.fixtures[name]
        q = data.mocap_quat[m]
        return data.mocap_pos[m].copy(), float(2 * np.arctan2(q[3], q[0]))

    def touching_both_fingers(self, data: mujoco.MjData) -> bool:
        assert self.ids is not None
        if data.ncon == 0:
            return False
        pairs = data.contact.geom[: data.ncon]
        ids = self.ids
        item = np.isin(pairs, list(ids.item_geoms))
        other = pairs[:, ::-1]
        left = (item & np.isin(other, list(ids.left_finger_geoms))).any()
        right = (item & np.isin(other, list(ids.right_finger_geoms))).any()
        return bool(left and right)

    def check(self, data: mujoco.MjData, start_height: float) -> dict[str, bool]:
        """Current truth of each event; the last one ("placed") is the success predicate."""
        pose = self.item_pose(data)
        holding = self.touching_both_fingers(data)
        return {"grasped": holding and pose[2] > start_height + LIFT_FOR_GRASP_M, "placed": self.placed(data, pose, holding=holding)}

    def placed(self, data: mujoco.MjData, pose: np.ndarray, holding: bool) -> bool:
        raise NotImplementedError


class PickPlace(Task):
    """Pick an object from the table and drop it into a container (or a pen into a cup)."""

    REGION_ITEM = ((-0.06, 0.06), (-0.15, -0.07))
    REGION_TARGET = ((-0.03, 0.03), (0.08, 0.12))
    REGION_DISTRACTOR = ((-0.1, -0.06), (0.0, 0.05))
    REGION_CUP = ((0.0, 0.06), (0.06, 0.11))

    def props(self) -> list[ET.Element]:
        item = {"marker": ob.marker, "banana": ob.banana, "pen": ob.pen}[self.spec.item]()
        target = ob.cup() if self.spec.target == "cup" else ob.container()
        bodies = [item, target]
        if self.spec.distractor:
            bodies.append(ob.distractor())
        return bodies

    def fixture_names(self) -> list[str]:
        return [self.spec.target]

    def sample_layout(self, rng: np.random.Generator) -> Layout:
        (x0, x1), (y0, y1) = self.REGION_ITEM
        if self.spec.item == "pen":
            # The pen lies diagonally, cap end either way: standing it up is then a pitch every
            # arm can make (the Franka's wrist pitches best about a diagonal axis, and with the
            # pen along x the turn drives its joint 7 into its limit).
            yaw = rng.uniform(-0.8, -0.6) + np.pi * rng.integers(0, 2)
        else:
            yaw = rng.uniform(-0.7, 0.7)
        layout: Layout = {self.spec.item: (rng.uniform(x0, x1), rng.uniform(y0, y1), yaw)}
        (x0, x1), (y0, y1) = self.REGION_CUP if self.spec.target == "cup" else self.REGION_TARGET
        layout[self.spec.target] = (rng.uniform(x0, x1), rng.uniform(y0, y1), 0.0)
        if self.spec.distractor:
            (x0, x1), (y0, y1) = self.REGION_DISTRACTOR
            layout["distractor"] = (rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-np.pi, np.pi))
        return layout

    def placed(self, data: mujoco.MjData, pose: np.ndarray, holding: bool) -> bool:
        if holding:
            return False
        centre, _ = self.fixture_pose(data, self.spec.target)
        rel = pose[:3] - centre
        if self.spec.target == "cup":
            # In the cup = its lower end inside the cup's wall, below the rim (it may lean).
            tip = self.item_lowest_point(data) - centre
            return bool(np.hypot(tip[0], tip[1]) < ob.CUP_RADIUS and tip[2] < ob.CUP_HEIGHT)
        inner = ob.BIN_INNER_HALF - 0.005
        return bool(abs(rel[0]) < inner and abs(rel[1]) < inner and rel[2] < ob.BIN_WALL_HEIGHT)


class Shelf(Task):
    """Take the book out of its holder and stand it in a shelf compartment."""

    REGION_HOLDER = ((-0.05, 0.02), (-0.15, -0.09))
    REGION_SHELF = ((0.02, 0.06), (0.07, 0.11))

    def props(self) -> list[ET.Element]:
        return [ob.book(), ob.book_holder(reversed_=self.spec.holder_reversed), ob.shelf()]

    def fixture_names(self) -> list[str]:
        return ["holder", "shelf"]

    def rest_height(self, name: str) -> float:
        return ob.WALL + ob.BOOK_HALF[2] if name == "book" else super().rest_height(name)

    def sample_layout(self, rng: np.random.Generator) -> Layout:
        (hx0, hx1), (hy0, hy1) = self.REGION_HOLDER
        hx, hy = rng.uniform(hx0, hx1), rng.uniform(hy0, hy1)
        (sx0, sx1), (sy0, sy1) = self.REGION_SHELF
        # The book starts in the holder's slot, a little off-centre along it.
        return {"holder": (hx, hy, 0.0), "book": (hx + rng.uniform(-0.01, 0.01), hy, 0.0), "shelf": (rng.uniform(sx0, sx1), rng.uniform(sy0, sy1), 0.0)}

    def compartment(self, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """World xy centre of the target slot and its board height."""
        pos, _ = self.fixture_pose(data, "shelf")
        if self.spec.target == "shelf_low":
            return pos[:2] + [ob.SHELF_LOW_OFFSET_X, 0.0], ob.SHELF_LOW_Z
        return pos[:2], ob.SHELF_TOP_Z

    def placed(self, data: mujoco.MjData, pose: np.ndarray, holding: bool) -> bool:
        if holding:
            return False
        centre, board = self.compartment(data)
        rel = pose[:2] - centre
        bottom = pose[2] - ob.BOOK_HALF[2]
        upright = quat_to_mat(pose[3:])[2, 2] > np.cos(np.radians(25))
        return bool(abs(rel[0]) < ob.SHELF_SLOT_HALF + 0.01 and abs(rel[1]) < ob.SHELF_HALF_WIDTH and board - 0.01 < bottom < board + 0.02 and upright)


class BareWorkcell(Task):
    """No task: the table and a coloured block (what `make_env(task=None)` builds)."""

    events = ()

    def __init__(self) -> None:
        super().__init__(VariantSpec("none", None, "bare workcell with a block", item="block", target="none"))

    def props(self) -> list[ET.Element]:
        return [block_prop()]

    def fixture_names(self) -> list[str]:
        return []

    def sample_layout(self, rng: np.random.Generator) -> Layout:
        return {"block": (*rng.uniform(-0.04, 0.04, size=2), rng.uniform(-np.pi, np.pi))}

    def check(self, data: mujoco.MjData, start_height: float) -> dict[str, bool]:
        return {}

    def placed(self, data: mujoco.MjData, pose: np.ndarray, holding: bool) -> bool:
        return False


FAMILIES: dict[str, type[Task]] = {"pick_place": PickPlace, "shelf": Shelf}
VARIANTS: Registry[VariantSpec] = Registry("task variant")
for _spec in (
    VariantSpec("pick_place", None, "marker into the white container", "marker", "container"),
    VariantSpec("pick_place", "S1", "new distractor on the table", "marker", "container", distractor=True, generalisation="scene"),
    VariantSpec("pick_place", "S2", "new object: a banana", "banana", "container", generalisation="scene"),
    VariantSpec("pick_place", "S3", "new container: a pen upright into a cup", "pen", "cup", generalisation="task"),
    VariantSpec("shelf", None, "book from its holder onto the top compartment", "book", "shelf_top"),
    VariantSpec("shelf", "S4", "book holder reversed", "book", "shelf_top", holder_reversed=True, generalisation="scene"),
    VariantSpec("shelf", "S5", "new lower compartment", "book", "shelf_low", generalisation="task"),
):
    VARIANTS.register(f"{_spec.task}/{_spec.key}", _spec)


def task_names() -> list[str]:
    return list(FAMILIES)


def variant_names(task: str) -> list[str | None]:
    """Variants of a task: None (the shared task) first."""
    if task not in FAMILIES:
        raise UnknownNameError("task", task, FAMILIES)
    return [VARIANTS.get(k).variant for k in VARIANTS.names() if k.startswith(f"{task}/")]


def get_variant(task: str, variant: str | None) -> VariantSpec:
    """The spec of a task variant; bad names raise errors listing the valid ones."""
    valid = variant_names(task)
    if variant not in valid:
        raise UnknownNameError(f"variant of {task}", variant, ["None" if v is None else v for v in valid])
    return VARIANTS.get(f"{task}/{variant or 'shared'}")


def make_task(task: str | None, variant: str | None = None) -> Task:
    """A task object for a scene (`task=None` gives the bare workcell)."""
    if task is None:
        if variant is not None:
            raise InvalidArgumentError("a variant needs a task")
        return BareWorkcell()
    spec = get_variant(task, variant)
    return FAMILIES[spec.task](spec)


def all_variants() -> list[VariantSpec]:
    return [VARIANTS.get(k) for k in VARIANTS.names()]


# -- fixed evaluation layouts ------------------------------------------------------------------
def generate_eval_layouts(seed: int = EVAL_LAYOUT_SEED, n: int = N_EVAL_LAYOUTS) -> dict[str, list[dict[str, list[float]]]]:
    """The evaluation layouts of every variant, from one seed (what `eval_layouts.json` holds)."""
    out: dict[str, list[dict[str, list[float]]]] = {}
    for k, spec in enumerate(all_variants()):
        rng = np.random.default_rng([seed, k])
        task = FAMILIES[spec.task](spec)
        out[f"{spec.task}/{spec.key}"] = [{name: [round(float(v), 5) for v in xyz] for name, xyz in task.sample_layout(rng).items()} for _ in range(n)]
    return out


_EVAL_CACHE: dict[str, Any] | None = None


def eval_layout(spec: VariantSpec, index: int) -> Layout:
    """Evaluation layout `index` (0–9) of a variant, from the stored file."""
    global _EVAL_CACHE
    if _EVAL_CACHE is None:
        _EVAL_CACHE = json.loads(EVAL_LAYOUTS_FILE.read_text())
    layouts = _EVAL_CACHE[f"{spec.task}/{spec.key}"]
    if not (isinstance(index, (int, np.integer)) and 0 <= index < len(layouts)):
        raise InvalidArgumentError(f"layout must be an integer in 0–{len(layouts) - 1}; got {index!r}")
    return {name: tuple(v) for name, v in layouts[index].items()}  # type: ignore[misc]


def write_eval_layouts() -> Path:
    """Regenerate `eval_layouts.json` (only when a task's layout sampler changes on purpose:
    every evaluation table depends on it). `python -c "from polybot.sim.tasks import
    write_eval_layouts; write_eval_layouts()"`."""
    EVAL_LAYOUTS_FILE.write_text(json.dumps(generate_eval_layouts(), indent=1) + "\n")
    return EVAL_LAYOUTS_FILE
