"""Triplet sampling for contrastive pretraining, across trajectories and robots (section 3.3).

For an anchor row a with closest-fixed-state difference d(p_a) (see `fixed_states`)::

    P(a) = { i : ‖d_xyz(a) − d_xyz(i)‖² < ε_xyz  and  geodesic(d_quat(a), d_quat(i)) < ε_quat }
    N(a) = every valid row not in P(a)

(the paper's text prints the positive inequality twice; the negative set is the complement).
Rows of every episode and every robot are candidates, so positives pair states across robots
whenever their motions relative to a fixed state agree.

Rules (our choices where the paper is silent):
- Only valid rows (those with a fixed state at or after them) are anchors, positives or
  negatives.
- Positives come uniformly from P(a) restricted to *other episodes*; only when an anchor has no
  positive in another episode does it fall back to P(a) in its own episode (the anchor row
  itself excluded), and only when that is empty too to the anchor row itself (the two
  augmentations still make that a non-trivial pair). `Triplets.positive_kind` records which.
  `prefer_other_episodes=False` samples uniformly from all of P(a) minus the anchor row instead.
- Negatives are uniform over N(a), by rejection: draw a uniform valid row, redraw those that
  fall in P(a). That is exactly uniform over the complement; the rare anchors still rejected
  after `_REJECTION_ROUNDS` rounds get an exact draw from their complement, and an anchor
  whose complement is empty (thresholds covering the whole dataset) gets a uniform row other
  than itself, flagged in `Triplets.negative_fallback`.

Indexing: a `scipy.spatial.cKDTree` over the valid rows' d_xyz answers the ε_xyz ball for the
whole anchor batch in one call; the quaternion test and the uniform choice per anchor are numpy
operations over the concatenated neighbour lists (no Python loop over pairs).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from polybot.errors import InvalidArgumentError
from polybot.learn.errors import DatasetUnusableError
from polybot.learn.fixed_states import FixedStateDifferences, quat_geodesic_distance

# Not stated in the paper (it names ε_xyz and ε_quat without values): our defaults. ε_xyz bounds
# the *squared* distance, as the paper writes it: 4e-4 m² is a 2 cm ball, under one full-scale
# 10 Hz step (2.5 cm); 0.2 rad is about 11°.
DEFAULT_EPS_XYZ_M2 = 0.02**2
DEFAULT_EPS_QUAT_RAD = 0.2

POSITIVE_OTHER_EPISODE = 0
POSITIVE_SAME_EPISODE = 1
POSITIVE_SELF = 2

_REJECTION_ROUNDS = 32


@dataclass(frozen=True, eq=False)
class Triplets:
    """One batch of (anchor, positive, negative) rows (indices into the training arrays).

    Attributes:
        anchor / positive / negative: (B,) int64 row indices.
        positive_kind: (B,) int8, POSITIVE_OTHER_EPISODE / POSITIVE_SAME_EPISODE / POSITIVE_SELF.
        negative_fallback: (B,) bool, anchors whose negative set was empty (see module docstring).
    """

    anchor: np.ndarray
    positive: np.ndarray
    negative: np.ndarray
    positive_kind: np.ndarray
    negative_fallback: np.ndarray


def _choose_per_owner(candidates: np.ndarray, owner: np.ndarray, n_owners: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A uniform candidate per owner; `owner` must be non-decreasing. Returns (choice, has_any)."""
    counts = np.bincount(owner, minlength=n_owners)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pick = first + np.floor(rng.random(n_owners) * counts).astype(np.int64)
    has = counts > 0
    choice = np.full(n_owners, -1, dtype=np.int64)
    choice[has] = candidates[pick[has]]
    return choice, has


class TripletSampler:
    """Samples anchors, positives and negatives from fixed-state differences (module docstring).

    Args:
        differences: d(p_i) of every row.
        episode_index: (N,) episode of every row (positives prefer other episodes).
        eps_xyz_m2: ε_xyz, bound on the squared xyz distance between differences (m²).
        eps_quat_rad: ε_quat, bound on the geodesic distance between difference rotations (rad).
        prefer_other_episodes: see module docstring.

    Raises:
        DatasetUnusableError: no row has a fixed state at or after it.
    """

    def __init__(
        self,
        differences: FixedStateDifferences,
        episode_index: np.ndarray,
        eps_xyz_m2: float = DEFAULT_EPS_XYZ_M2,
        eps_quat_rad: float = DEFAULT_EPS_QUAT_RAD,
        prefer_other_episodes: bool = True,
    ) -> None:
        if not (math.isfinite(eps_xyz_m2) and eps_xyz_m2 > 0):
            raise InvalidArgumentError(f"eps_xyz_m2 must be a positive squared distance (m²); got {eps_xyz_m2}")
        if not (math.isfinite(eps_quat_rad) and 0 < eps_quat_rad <= math.pi):
            raise InvalidArgumentError(f"eps_quat_rad must be in (0, π]; got {eps_quat_rad}")
        episode_index = np.asarray(episode_index)
        if episode_index.shape != differences.valid.shape:
            raise InvalidArgumentError(f"episode_index must be ({differences.valid.size},); got {episode_index.shape}")
        self.rows = differences.valid_rows.astype(np.int64)  # compact index j → global row
        if self.rows.size == 0:
            raise DatasetUnusableError("no row has a fixed state at or after it: mark fixed states before contrastive pretraining")
        self.eps_xyz_m2 = float(eps_xyz_m2)
        self.eps_quat_rad = float(eps_quat_rad)
        self.prefer_other_episodes = bool(prefer_other_episodes)
        self._d_xyz = np.ascontiguousarray(differences.d_xyz[self.rows])
        self._d_quat = np.ascontiguousarray(differences.d_quat[self.rows])
        self._episode = episode_index[self.rows].astype(np.int64)
        self._compact = np.full(differences.valid.size, -1, dtype=np.int64)
        self._compact[self.rows] = np.arange(self.rows.size)
        self._tree = cKDTree(self._d_xyz)
        # query_ball_point includes the boundary (≤ r); the strict test below decides, and the
        # tiny inflation keeps rounding from dropping a row that passes it.
        self._radius = math.sqrt(self.eps_xyz_m2) * (1.0 + 1e-9) + 1e-15

    @property
    def num_rows(self) -> int:
        """Rows that can be sampled (the valid ones)."""
        return int(self.rows.size)

    def _similar(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Element-wise: is compact row b[k] within both thresholds of compact row a[k]?"""
        sq = np.sum((self._d_xyz[a] - self._d_xyz[b]) ** 2, axis=1)
        ang = quat_geodesic_distance(self._d_quat[a], self._d_quat[b])
        return (sq < self.eps_xyz_m2) & (ang < self.eps_quat_rad)

    def is_positive(self, anchor_rows: np.ndarray, other_rows: np.ndarray) -> np.ndarray:
        """Element-wise: is global row other_rows[k] in P(anchor_rows[k])? (Both must be valid.)"""
        a, b = self._compact[np.asarray(anchor_rows)], self._compact[np.asarray(other_rows)]
        if np.any(a < 0) or np.any(b < 0):
            raise InvalidArgumentError("rows without a fixed state at or after them are neither positives nor negatives")
        return self._similar(a, b)

    def sample_anchors(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform valid rows (global indices)."""
        return self.rows[rng.integers(0, self.rows.size, size=batch_size)]

    def sample(self, batch_size: int, rng: np.random.Generator) -> Triplets:
        """A batch of uniform anchors with their positives and negatives."""
        return self.sample_for(self.sample_anchors(batch_size, rng), rng)

    def sample_for(self, anchor_rows: np.ndarray, rng: np.random.Generator) -> Triplets:
        """Positives and negatives for given anchor rows (global indices of valid rows)."""
        anchor_rows = np.asarray(anchor_rows, dtype=np.int64).reshape(-1)
        a = self._compact[anchor_rows]
        if np.any(a < 0):
            raise InvalidArgumentError("anchors must be rows with a fixed state at or after them")
        positive, kind = self._positives(a, rng)
        negative, fallback = self._negatives(a, rng)
        return Triplets(
            anchor=anchor_rows,
            positive=self.rows[positive],
            negative=self.rows[negative],
            positive_kind=kind,
            negative_fallback=fallback,
        )

    def _positives(self, a: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        n = a.size
        balls = self._tree.query_ball_point(self._d_xyz[a], r=self._radius, return_sorted=False)
        lengths = np.fromiter((len(ball) for ball in balls), dtype=np.int64, count=n)
        flat = np.fromiter(itertools.chain.from_iterable(balls), dtype=np.int64, count=int(lengths.sum()))
        owner = np.repeat(np.arange(n), lengths)  # non-decreasing: candidates grouped by anchor
        inside = self._similar(a[owner], flat) & (flat != a[owner])
        other_episode = self._episode[flat] != self._episode[a[owner]]
        kind = np.full(n, POSITIVE_SELF, dtype=np.int8)
        positive = a.copy()
        if self.prefer_other_episodes:
            tiers = ((inside & other_episode, POSITIVE_OTHER_EPISODE), (inside & ~other_episode, POSITIVE_SAME_EPISODE))
        else:
            tiers = ((inside, POSITIVE_OTHER_EPISODE),)
        todo = np.ones(n, dtype=bool)
        for mask, tier_kind in tiers:
            choice, has = _choose_per_owner(flat[mask], owner[mask], n, rng)
            take = todo & has
            positive[take] = choice[take]
            kind[take] = tier_kind
            todo &= ~has
        if not self.prefer_other_episodes:  # one pool: label by where the positive came from
            same = (kind == POSITIVE_OTHER_EPISODE) & (self._episode[positive] == self._episode[a])
            kind[same] = POSITIVE_SAME_EPISODE
        return positive, kind

    def _negatives(self, a: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        n, m = a.size, self.rows.size
        negative = rng.integers(0, m, size=n)
        pending = np.flatnonzero(self._similar(a, negative))
        for _ in range(_REJECTION_ROUNDS):
            if pending.size == 0:
                break
            negative[pending] = rng.integers(0, m, size=pending.size)
            pending = pending[self._similar(a[pending], negative[pending])]
        fallback = np.zeros(n, dtype=bool)
        everyone = np.arange(m)
        for k in pending:  # rare: anchors whose positive set is most of the dataset
            complement = np.flatnonzero(~self._similar(np.full(m, a[k]), everyone))
            if complement.size:
                negative[k] = complement[rng.integers(0, complement.size)]
            else:
                others = everyone[everyone != a[k]]
                negative[k] = others[rng.integers(0, others.size)] if others.size else a[k]
                fallback[k] = True
        return negative, fallback
