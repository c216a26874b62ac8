"""Storage logistics: every brick is on top of its bin when it is needed, bins respect their
capacity and colour, and the plan meets the lower bound on compartment moves."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from services.planning.blueprint import random_blueprint
from services.planning.build_order import optimal_plan
from services.planning.errors import PlanningError
from services.planning.greedy import greedy_plan
from services.planning.storage import BIN_CAPACITY, StoragePlan, lower_bound, plan_storage
from services.planning.wall import build_wall
from services.vocab import BrickType

pytestmark = pytest.mark.timeout(30)
R, G, B = BrickType.RED, BrickType.GREEN, BrickType.BLUE
ORANGE = BrickType.ORANGE


def simulate(plan: StoragePlan, sequence: list[BrickType], capacity=BIN_CAPACITY) -> int:
    """Run the plan on a model store (LIFO stacks, one bin per compartment in reach, every
    compartment starting at its home slot 0); return the moves it took."""
    pos: dict[int, int] = {}
    stacks: dict[tuple[int, int], list[int]] = {}
    moves = 0
    for brick, c, slot in plan.loading:
        if pos.get(c, 0) != slot:
            moves += 1
            pos[c] = slot
        stack = stacks.setdefault((c, slot), [])
        assert not stack or sequence[stack[0]] == sequence[brick], "one colour per bin"
        stack.append(brick)
        assert len(stack) <= capacity[sequence[brick]], "bin over capacity"
    assert sorted(b for s in stacks.values() for b in s) == list(range(len(sequence)))
    for i, (c, slot) in enumerate(plan.taking):
        if pos.get(c, 0) != slot:
            moves += 1
            pos[c] = slot
        assert stacks[(c, slot)][-1] == i, f"brick {i} is not on top of its bin"
        stacks[(c, slot)].pop()
    return moves


def test_colour_trip_meets_the_lower_bound_and_every_brick_is_on_top() -> None:
    rng = np.random.default_rng(11)
    for _ in range(60):
        wall = build_wall(random_blueprint(rng))
        for build in (optimal_plan(wall), greedy_plan(wall)):
            seq = [b.kind for b in build.order]
            plan = plan_storage(seq)
            assert simulate(plan, seq) == plan.moves
            assert plan.moves == lower_bound(seq) == 24
            assert plan.loading_moves == 12 and plan.unloading_moves == 12


def test_store_is_exactly_full_with_the_colour_bricks() -> None:
    seq = [b.kind for b in optimal_plan(build_wall(random_blueprint(4))).order]
    plan = plan_storage(seq)
    assert len(plan.bins) == 15
    assert Counter(b.kind for b in plan.bins) == {R: 5, G: 5, B: 5}
    assert all(len(b.bricks) == BIN_CAPACITY[b.kind] for b in plan.bins)
    assert Counter(b.compartment for b in plan.bins) == {0: 5, 1: 5, 2: 5}


def test_orange_trip_takes_fourteen_moves() -> None:
    seq = [ORANGE] * 10
    plan = plan_storage(seq)
    # 10 single-brick bins over 3 compartments: 7 moves to load, 7 to unload.
    assert plan.moves == 14 == lower_bound(seq)
    assert simulate(plan, seq) == 14


def test_parking_a_bin_costs_extra_moves_when_it_must() -> None:
    # One compartment, two-brick bins, R G R G: the R bin must be left half full and
    # revisited: 1 move to load the second bin, then G, back to R, back to G = 4 moves.
    seq = [R, G, R, G]
    cap = {R: 2, G: 2}
    plan = plan_storage(seq, compartments=1, bins_per_compartment=2, capacity=cap)
    assert plan.loading_moves == 1 and plan.unloading_moves == 3
    assert plan.moves == 4 > lower_bound(seq, 1, cap)
    assert simulate(plan, seq, cap) == 4


def test_parking_search_finds_the_fewest_moves() -> None:
    # Small stores where the one-sweep plan is impossible: the budgeted search against
    # every assignment of bricks to bins.
    cap = {R: 2, G: 2, B: 1}
    above_bound = 0
    for seq in ([R, G, B, R, G], [R, G, R, B, G], [G, R, B, R, G, B]):
        plan = plan_storage(seq, compartments=2, bins_per_compartment=2, capacity=cap)
        assert simulate(plan, seq, cap) == plan.moves
        assert plan.moves == _brute_force(seq, 2, 2, cap)
        above_bound += plan.moves > lower_bound(seq, 2, cap)
    assert above_bound == 2


def _brute_force(seq, n_comp, per, cap) -> int:
    """Fewest moves over every way to group bricks into bins and bins into compartments."""
    import itertools

    best = None
    n = len(seq)
    slots = [(c, s) for c in range(n_comp) for s in range(per)]
    for assign in itertools.product(range(len(slots)), repeat=n):
        contents: dict[int, list[int]] = {}
        for i, b in enumerate(assign):
            contents.setdefault(b, []).append(i)
        if any(len({seq[i] for i in v}) > 1 or len(v) > cap[seq[v[0]]] for v in contents.values()):
            continue
        opened = Counter(slots[b][0] for b in contents)
        loading = sum(k - 1 for k in opened.values())
        last: dict[int, int] = {}
        unloading = 0
        for b in assign:
            c = slots[b][0]
            unloading += c in last and last[c] != b
            last[c] = b
        cost = loading + unloading
        best = cost if best is None else min(best, cost)
    return best


def test_more_bricks_than_the_store_holds_is_an_error() -> None:
    with pytest.raises(PlanningError, match="16 bins needed"):
        plan_storage([B] * 16)
