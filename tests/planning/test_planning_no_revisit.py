"""The paper's stricter problem (each stand at most once) against exhaustive enumeration, and
a blueprint that shows why the planner allows driving back to a stand."""

from __future__ import annotations

import numpy as np
import pytest
from planning_reference import exhaustive

from services.planning.blueprint import parse_blueprint, random_blueprint
from services.planning.build_order import optimal_plan
from services.planning.config import PlannerConfig
from services.planning.errors import PlanningError
from services.planning.no_revisit import optimal_no_revisit_plan
from services.planning.wall import build_wall

pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize(
    ("layers", "cfg", "n_plain", "n_revisit"),
    [
        (2, PlannerConfig(), 60, 0),
        (3, PlannerConfig(reach=0.6, stand_offset=0.6), 10, 5),
        (4, PlannerConfig(), 5, 3),
    ],
)
def test_no_revisit_search_matches_exhaustive_enumeration(
    layers: int, cfg: PlannerConfig, n_plain: int, n_revisit: int
) -> None:
    # Walls whose unrestricted optimum drives back to a stand are where the two problems
    # differ, so those are collected on purpose, with some plain ones.
    rng = np.random.default_rng(77 + layers)
    plain = revisit = 0
    for _ in range(3000):
        if plain >= n_plain and revisit >= n_revisit:
            break
        bp = random_blueprint(rng, layers)
        wall = build_wall(bp, cfg)
        free = optimal_plan(wall)
        xs = [s.x for s in free.stands]
        if len(set(xs)) != len(xs):
            if revisit >= n_revisit:
                continue
            revisit += 1
        else:
            if plain >= n_plain:
                continue
            plain += 1
        want = exhaustive(bp, cfg, max_len=free.n_stands + 2, revisit=False)
        if want is None:
            with pytest.raises(PlanningError):
                optimal_no_revisit_plan(wall)
            continue
        got = optimal_no_revisit_plan(wall)
        gx = [s.x for s in got.stands]
        assert len(set(gx)) == len(gx)
        assert (got.n_stands, got.distance) == (want[0], pytest.approx(want[1], abs=1e-9))
        assert (free.n_stands, free.distance) <= (got.n_stands, got.distance + 1e-9)
    assert (plain, revisit) == (n_plain, n_revisit)


def test_some_walls_need_a_stand_twice() -> None:
    # Only the leftmost stand (0.825) reaches the red at x = 0.15 of the bottom and top
    # layers, and the top one waits (through the green and blue below it) for the bottom
    # blue at x = 1.8, which that stand cannot reach: it must be visited before and after.
    bp = parse_blueprint(
        "R B R G G R R\nG R G B R R R\nR B R G G R R\nG B G R R R R\nR R R R B G G\n"
    )
    wall = build_wall(bp)
    plan = optimal_plan(wall)
    xs = [s.x for s in plan.stands]
    assert xs.count(0.825) == 2
    with pytest.raises(PlanningError, match="uses each stand once"):
        optimal_no_revisit_plan(wall, extra=3)
