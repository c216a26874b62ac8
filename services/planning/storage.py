"""Storage logistics: which bin each brick rides in, the loading order at the pile, and the
compartment moves, fewest first.

The store has 3 compartments x 5 bins; a compartment slides on a belt drive so that one of
its bins is in the arm's reach. A bin holds bricks of one colour, stacked and taken last in,
first out. Bricks of one colour are interchangeable, so the plan decides, for each brick in
placement order, the bin it is taken from; each bin is then loaded in reverse order of taking
(the next brick to place is on top) and bins are visited in one sweep while loading.

Cost model (each move is one belt-drive motion, regardless of how far it goes):
- loading a compartment's n bins, starting at its home slot, takes n - 1 moves, and it ends
  at the bin that is unloaded first;
- unloading takes one move each time a compartment changes bin.
Every bin has to be loaded and visited once, so 2 x (bins - compartments) moves is a lower
bound; only leaving a bin before it is empty (parking it) and coming back costs more.
First try to meet the bound: fill each colour's bins with consecutive bricks of that colour,
so each bin is needed over one interval of the build, and split the intervals over the
compartments so that none holds two that overlap (a small exact search). If that fails, an
exact search takes over: depth-first over (next brick, per compartment: open bin, parked
bins, bins opened), compartments symmetric, failed states remembered, with a move budget
that grows from the lower bound, so the first plan found has the fewest moves.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from services.vocab import BrickType

from .errors import PlanningError

BIN_CAPACITY: dict[BrickType, int] = {
    BrickType.ORANGE: 1,
    BrickType.BLUE: 1,
    BrickType.GREEN: 2,
    BrickType.RED: 4,
}


@dataclass(frozen=True, slots=True)
class BinPlan:
    compartment: int
    slot: int  # 0 = the compartment's home position
    kind: BrickType
    bricks: tuple[int, ...]  # placement indices, bottom of the stack first


@dataclass(frozen=True, slots=True)
class StoragePlan:
    bins: tuple[BinPlan, ...]
    loading: tuple[tuple[int, int, int], ...]  # (placement index, compartment, slot), pile order
    taking: tuple[tuple[int, int], ...]  # per placement: (compartment, slot)
    loading_moves: int
    unloading_moves: int

    @property
    def moves(self) -> int:
        return self.loading_moves + self.unloading_moves


# A compartment during unloading: (open bin, parked bins, bins opened); a bin is
# (label, kind, bricks left); labels count up in the order a compartment opens its bins.
_Bin = tuple[int, int, int]
_Comp = tuple[_Bin | None, tuple[_Bin, ...], int]


def _shape(comps: list[_Comp]) -> tuple:
    """What the future depends on: compartments are interchangeable, bin labels are not."""
    out = []
    for cur, parked, opened in comps:
        cur_shape = (cur[1], cur[2]) if cur and cur[2] else (-1, 0)
        out.append((cur_shape, tuple(sorted((b[1], b[2]) for b in parked)), opened))
    out.sort()
    return tuple(out)


class _Search:
    def __init__(self, kinds: list[int], caps: list[int], n_comp: int, n_bins: int, per: int):
        self.kinds, self.caps, self.per = kinds, caps, per
        self.n_bins, self.n_comp = n_bins, n_comp
        self.left = [0] * len(caps)  # bricks of each kind not yet put in an opened bin
        for k in kinds:
            self.left[k] += 1
        self.comps: list[_Comp] = [(None, (), 0)] * n_comp
        self.path: list[tuple[int, int]] = []
        self.failed: dict[tuple, int] = {}

    def h(self) -> int:
        """Moves still certain to come: each bin not yet opened costs two, except the first
        bin of a compartment not used yet."""
        remaining = self.n_bins - sum(c[2] for c in self.comps)
        idle = sum(1 for c in self.comps if c[2] == 0)
        return 2 * max(remaining - idle, 0)

    def options(self, c: int, kind: int) -> list[tuple[int, _Bin, _Comp, bool]]:
        """(cost, bin, new compartment, opened fresh) for compartment c giving one `kind`."""
        cur, parked, opened = self.comps[c]
        if cur and cur[1] == kind and cur[2] > 0:
            return [(0, cur, ((cur[0], kind, cur[2] - 1), parked, opened), False)]
        keep = parked + ((cur,) if cur and cur[2] > 0 else ())
        out = []
        seen_left: set[int] = set()
        for b in parked:
            if b[1] == kind and b[2] not in seen_left:
                seen_left.add(b[2])
                rest = tuple(p for p in keep if p is not b)
                out.append((1, b, ((b[0], kind, b[2] - 1), rest, opened), False))
        if self.left[kind] > 0 and opened < self.per:
            fill = min(self.caps[kind], self.left[kind])
            new = ((opened, kind, fill - 1), keep, opened + 1)
            out.append((0 if opened == 0 else 2, (opened, kind, fill), new, True))
        return out

    def dfs(self, i: int, cost: int, budget: int) -> bool:
        if cost + self.h() > budget:
            return False
        if i == len(self.kinds):
            return True
        key = (i, _shape(self.comps))
        if self.failed.get(key, budget + 1) <= cost:
            return False
        kind = self.kinds[i]
        tried: set[tuple] = set()
        moves = [
            (step, c, b, new, fresh)
            for c in range(self.n_comp)
            for step, b, new, fresh in self.options(c, kind)
        ]
        # Cheapest first; among fresh bins, the emptiest compartment first (keeps room).
        moves.sort(key=lambda m: (m[0], self.comps[m[1]][2]))
        for step, c, b, new, fresh in moves:
            old = self.comps[c]
            self.comps[c] = new
            sig = _shape(self.comps)
            if sig not in tried:
                tried.add(sig)
                if fresh:
                    self.left[kind] -= b[2]
                self.path.append((c, b[0]))
                if self.dfs(i + 1, cost + step, budget):
                    return True
                self.path.pop()
                if fresh:
                    self.left[kind] += b[2]
            self.comps[c] = old
        self.failed[key] = cost
        return False


def plan_storage(
    sequence: Sequence[BrickType],
    *,
    compartments: int = 3,
    bins_per_compartment: int = 5,
    capacity: dict[BrickType, int] | None = None,
) -> StoragePlan:
    """Plan bins and moves for bricks taken in `sequence` order (the build order)."""
    cap = capacity or BIN_CAPACITY
    kinds_used = sorted(set(sequence), key=lambda k: k.value)
    index = {k: j for j, k in enumerate(kinds_used)}
    n_bins = _bins_needed(sequence, cap)
    if n_bins > compartments * bins_per_compartment:
        total = Counter(sequence)
        raise PlanningError(
            f"{n_bins} bins needed for "
            f"{', '.join(f'{n} {k.name.lower()}' for k, n in total.items())}, "
            f"the store has {compartments * bins_per_compartment}"
        )
    search = _Search(
        [index[k] for k in sequence],
        [cap[k] for k in kinds_used],
        compartments,
        n_bins,
        bins_per_compartment,
    )
    fast = _interval_labels(sequence, cap, compartments, bins_per_compartment)
    if fast is not None:
        return _finish(fast, sequence, compartments)
    budget = lower_bound(sequence, compartments, cap)
    # Each extra move is a parked bin revisited; a plan with at most one per brick exists
    # whenever the bins fit, so the loop ends.
    while budget <= lower_bound(sequence, compartments, cap) + 2 * len(sequence) + 2:
        search.failed.clear()
        if search.dfs(0, 0, budget):
            return _finish(search.path, sequence, compartments)
        budget += 1
    raise PlanningError("no storage plan fits the store")


def _interval_labels(
    sequence: Sequence[BrickType], cap: dict[BrickType, int], n_comp: int, per: int
) -> list[tuple[int, int]] | None:
    """(compartment, bin label) per placement meeting the lower bound, or None."""
    groups: list[list[int]] = []  # each a bin: placement indices, in order
    open_: dict[BrickType, list[int]] = {}
    for i, kind in enumerate(sequence):
        g = open_.get(kind)
        if g is None or len(g) == cap[kind]:
            g = open_[kind] = []
            groups.append(g)
        g.append(i)
    groups.sort(key=lambda g: g[0])
    need_all = len(groups) >= n_comp  # the bound assumes every compartment is used
    assign = [0] * len(groups)
    failed: set[tuple] = set()

    def place(j: int, comps: list[tuple[int, int]]) -> bool:
        if j == len(groups):
            return not need_all or all(cnt > 0 for _, cnt in comps)
        key = (j, tuple(sorted(comps)))
        if key in failed:
            return False
        tried = set()
        for c, (end, cnt) in enumerate(comps):
            if end < groups[j][0] and cnt < per and (end, cnt) not in tried:
                tried.add((end, cnt))
                comps[c] = (groups[j][-1], cnt + 1)
                assign[j] = c
                if place(j + 1, comps):
                    return True
                comps[c] = (end, cnt)
        failed.add(key)
        return False

    if not place(0, [(-1, 0)] * n_comp):
        return None
    labels: list[tuple[int, int]] = [(0, 0)] * len(sequence)
    count = [0] * n_comp
    for g, c in zip(groups, assign, strict=True):
        for i in g:
            labels[i] = (c, count[c])
        count[c] += 1
    return labels


def _bins_needed(sequence: Sequence[BrickType], cap: dict[BrickType, int]) -> int:
    return sum(math.ceil(n / cap[k]) for k, n in Counter(sequence).items())


def _finish(
    labels: list[tuple[int, int]], sequence: Sequence[BrickType], compartments: int
) -> StoragePlan:
    """Turn (compartment, bin label) per placement into slots, stacks and a loading order."""
    opened = [0] * compartments
    for c, label in labels:
        opened[c] = max(opened[c], label + 1)
    # Loading starts at the home slot and ends at the bin unloaded first (label 0).
    slot = {(c, lb): opened[c] - 1 - lb for c, lb in set(labels)}
    contents: dict[tuple[int, int], list[int]] = {}
    for i, cl in enumerate(labels):
        contents.setdefault(cl, []).append(i)
    bins = tuple(
        BinPlan(c, slot[(c, lb)], sequence[idx[0]], tuple(reversed(idx)))
        for (c, lb), idx in sorted(contents.items(), key=lambda kv: (kv[0][0], slot[kv[0]]))
    )
    loading = tuple(
        (brick, b.compartment, b.slot)
        for b in sorted(bins, key=lambda b: (b.slot, b.compartment))
        for brick in b.bricks
    )
    taking = tuple((c, slot[(c, lb)]) for c, lb in labels)
    return StoragePlan(
        bins, loading, taking, sum(max(k - 1, 0) for k in opened), count_unloading_moves(taking)
    )


def count_unloading_moves(taking: Sequence[tuple[int, int]]) -> int:
    """Moves while unloading: a compartment changing slot between two takes from it."""
    last: dict[int, int] = {}
    moves = 0
    for c, s in taking:
        moves += c in last and last[c] != s
        last[c] = s
    return moves


def lower_bound(
    sequence: Sequence[BrickType], compartments: int = 3, capacity: dict | None = None
) -> int:
    """Every bin must be loaded and visited once: 2 moves per bin beyond one per compartment."""
    return 2 * max(_bins_needed(sequence, capacity or BIN_CAPACITY) - compartments, 0)
