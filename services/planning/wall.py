"""Geometry of the colour segment: brick extents, support, candidate stands, reach windows.

Everything the search needs is reduced here to small integer tables, because within a
layer bricks go left to right (rule 4 of the paper), so what is built is a vector of
per-layer prefix counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.vocab import BrickType

from .blueprint import Blueprint
from .config import PlannerConfig, in_reach
from .errors import PlanningError

_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class Brick:
    layer: int  # 0 = bottom
    index: int  # 0 = leftmost
    kind: BrickType
    x_left: float
    x_right: float

    @property
    def centre(self) -> float:
        return 0.5 * (self.x_left + self.x_right)


@dataclass(frozen=True, slots=True)
class Wall:
    """A blueprint laid out along x from the wall's left end, plus the search tables.

    need[k][i]: bricks of layer k-1 that must be built before brick i of layer k can be
    (1 + the index of the rightmost brick below that it overlaps; 0 on the ground).
    support[k][m]: how many bricks of layer k can stand when m bricks of layer k-1 are built.
    lo[k][s], hi[k][s]: the bricks of layer k whose centres stand s reaches are lo..hi-1.
    """

    bricks: tuple[tuple[Brick, ...], ...]
    stands: np.ndarray  # sorted candidate stand x positions, metres
    need: np.ndarray  # (L, n) int
    support: np.ndarray  # (L, n + 1) int
    lo: np.ndarray  # (L, S) int
    hi: np.ndarray  # (L, S) int
    step: np.ndarray  # (L, n + 1, n + 1, S) int: new count of layer k from (count, below, stand)

    @property
    def n_layers(self) -> int:
        return len(self.bricks)

    @property
    def per_layer(self) -> int:
        return len(self.bricks[0])

    @property
    def full(self) -> tuple[int, ...]:
        return tuple(len(layer) for layer in self.bricks)


def layout(blueprint: Blueprint, gap: float = 0.0) -> tuple[tuple[Brick, ...], ...]:
    """Place each layer's bricks from x = 0, left to right, `gap` apart."""
    layers = []
    for k, kinds in enumerate(blueprint.layers):
        x, row = 0.0, []
        for i, kind in enumerate(kinds):
            row.append(Brick(k, i, kind, x, x + kind.length))
            x += kind.length + gap
        layers.append(tuple(row))
    return tuple(layers)


def _overlaps(a: Brick, b: Brick) -> bool:
    return max(a.x_left, b.x_left) < min(a.x_right, b.x_right) - _EPS


def build_wall(blueprint: Blueprint, config: PlannerConfig | None = None) -> Wall:
    """Lay out the blueprint and derive the integer tables the planners search over."""
    cfg = config or PlannerConfig()
    bricks = layout(blueprint, cfg.gap)
    n_layers, n = len(bricks), len(bricks[0])
    if any(len(layer) != n for layer in bricks):
        raise PlanningError("all layers must hold the same number of bricks")
    left = np.array([[b.x_left for b in row] for row in bricks])
    right = np.array([[b.x_right for b in row] for row in bricks])
    need = np.zeros((n_layers, n), dtype=np.int64)
    for k in range(1, n_layers):
        # over[i, j]: brick i of layer k rests (in part) on brick j of layer k-1.
        over = np.maximum(left[k][:, None], left[k - 1][None, :]) < (
            np.minimum(right[k][:, None], right[k - 1][None, :]) - _EPS
        )
        last = np.where(over.any(axis=1), n - np.argmax(over[:, ::-1], axis=1), 0)
        # Prefix building needs `need` non-decreasing, which holds for any left-to-right layout.
        need[k] = np.maximum.accumulate(last)
    support = np.stack(
        [np.searchsorted(need[k], np.arange(n + 1), side="right") for k in range(n_layers)]
    )
    centre = 0.5 * (left + right)
    stands = np.unique(np.round(centre + cfg.stand_offset, 9))
    reach = in_reach(stands[None, :, None], centre[:, None, :], cfg)  # (L, S, n)
    anyr = reach.any(axis=2)
    lo = np.where(anyr, np.argmax(reach, axis=2), n)
    hi = np.where(anyr, n - np.argmax(reach[:, :, ::-1], axis=2), n)
    gaps = anyr & (reach.sum(axis=2) != hi - lo)
    if gaps.any():
        k, s = map(int, np.argwhere(gaps)[0])
        raise PlanningError(
            f"reach of stand x={stands[s]:.3f} m is not one interval in layer {k + 1}"
        )
    unreached = ~reach.any(axis=1)  # (L, n)
    if unreached.any():
        k, i = map(int, np.argwhere(unreached)[0])
        b = bricks[k][i]
        raise PlanningError(
            f"brick {b.kind.value} at layer {k + 1}, position {i + 1} "
            f"(x={b.centre:.3f} m) is out of reach of every stand"
        )
    # The closure rule of one layer tabulated over (its count, the final count below, stand),
    # so the vectorised search does one table look-up per layer.
    c = np.arange(n + 1)[:, None, None]
    below = np.arange(n + 1)[None, :, None]
    step = np.empty((n_layers, n + 1, n + 1, len(stands)), dtype=np.int64)
    for k in range(n_layers):
        cap = support[k][below] if k else np.full_like(below, n)
        lo_k, hi_k = lo[k][None, None, :], hi[k][None, None, :]
        grown = np.maximum(c, np.minimum(hi_k, cap))
        step[k] = np.where((lo_k <= c) & (c < hi_k), grown, c)
    return Wall(bricks, stands, need, support, lo, hi, step)


def closure(wall: Wall, counts: tuple[int, ...], s: int) -> tuple[int, ...]:
    """Counts after standing at stand s: the paper's four rules applied until nothing changes.

    Lower layers never depend on upper ones, so one bottom-up pass reaches the fixpoint.
    """
    out = list(counts)
    for k in range(wall.n_layers):
        c = out[k]
        if wall.lo[k, s] <= c < wall.hi[k, s]:
            cap = wall.support[k, out[k - 1]] if k else wall.per_layer
            out[k] = max(c, min(int(wall.hi[k, s]), int(cap)))
    return tuple(out)


def closure_many(wall: Wall, states: np.ndarray) -> np.ndarray:
    """`closure` for every state (N, L) against every stand at once -> (N, S, L)."""
    n_states, n_layers = states.shape
    n_stands, base = len(wall.stands), wall.per_layer + 1
    out = np.empty((n_states, n_stands, n_layers), dtype=np.int64)
    stand = np.arange(n_stands)[None, :]
    below = np.full((n_states, n_stands), wall.per_layer, dtype=np.int64)
    for k in range(n_layers):
        flat = wall.step[k].reshape(-1)
        idx = (states[:, k : k + 1] * base + (below if k else 0)) * n_stands + stand
        below = out[:, :, k] = flat[idx]
    return out
