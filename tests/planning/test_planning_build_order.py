"""The build-order search is exactly optimal (min |S|, then d_S) and its plans obey the rules.

Exactness is checked against `planning_reference`, a naive set-based simulator that
enumerates stand sequences, on hundreds of random 1-3 layer walls and several reach models.
"""

from __future__ import annotations

import numpy as np
import pytest
from planning_reference import exhaustive, replay

from services.planning.blueprint import Blueprint, parse_blueprint, random_blueprint
from services.planning.build_order import optimal_plan
from services.planning.config import PlannerConfig
from services.planning.errors import PlanningError
from services.planning.greedy import greedy_plan
from services.planning.wall import build_wall

pytestmark = pytest.mark.timeout(60)


def plan(text: str, cfg: PlannerConfig | None = None, layers: int | None = None):
    return optimal_plan(build_wall(parse_blueprint(text, n_layers=layers), cfg))


def test_hand_worked_one_layer_needs_two_stands_1_95_m_apart() -> None:
    # Centres 0.15 .. 1.05 (R), 1.5, 2.1 (G), 3.0 (B). Only the stand at 0.825 reaches the
    # first brick and it builds up to the G at 1.5; only 2.775 covers 2.1 and 3.0 at once.
    p = plan("R R R R G G B", layers=1)
    assert [s.x for s in p.stands] == pytest.approx([0.825, 2.775])
    assert [len(s.bricks) for s in p.stands] == [5, 2]
    assert p.distance == pytest.approx(1.95)


def test_hand_worked_second_stand_is_the_nearer_of_two_that_finish() -> None:
    # B at 0.6 forces the stand 1.275 (builds B + three R); both 2.625 and 2.925 reach the
    # rest (2.25 .. 3.3); the nearer one wins on d_S.
    p = plan("B R R R R G G", layers=1)
    assert [s.x for s in p.stands] == pytest.approx([1.275, 2.625])
    assert p.distance == pytest.approx(1.35)


def test_hand_worked_identical_layers_build_in_two_stands() -> None:
    p = plan("B G G R R R R\n" * 5)
    assert [s.x for s in p.stands] == pytest.approx([1.275, 2.775])
    assert [len(s.bricks) for s in p.stands] == [10, 25]


def test_support_waits_for_every_brick_below() -> None:
    # The top blue (2.4..3.6) rests on four reds that only the right stand reaches.
    p = plan("R R R R G G B\nB G G R R R R", layers=2)
    last = p.stands[-1]
    assert (1, 6) in {(b.layer, b.index) for b in last.bricks}
    assert [s.x for s in p.stands] == pytest.approx([0.825, 2.775])


CASES = [
    (1, PlannerConfig(), 100),
    (1, PlannerConfig(reach=0.45, stand_offset=0.45), 100),
    (2, PlannerConfig(), 100),
    (2, PlannerConfig(gap=0.1), 60),
    (2, PlannerConfig(reach=0.45, stand_offset=0.45), 50),
    (3, PlannerConfig(), 120),
    (3, PlannerConfig(gap=0.1), 40),
    (3, PlannerConfig(reach=0.45, stand_offset=0.45), 12),
]


@pytest.mark.parametrize(("layers", "cfg", "n"), CASES)
def test_search_matches_exhaustive_enumeration_of_stand_sequences(
    layers: int, cfg: PlannerConfig, n: int
) -> None:
    rng = np.random.default_rng(1000 + 10 * layers + n)
    for _ in range(n):
        bp = random_blueprint(rng, layers)
        best_b, best_d = exhaustive(bp, cfg)
        got = optimal_plan(build_wall(bp, cfg))
        assert (got.n_stands, got.distance) == (best_b, pytest.approx(best_d, abs=1e-9)), (
            bp.to_text()
        )


def _assert_plan_obeys_rules(bp: Blueprint, cfg: PlannerConfig, p) -> None:
    ref = replay(bp, cfg, [s.x for s in p.stands])
    assert [{(b.layer, b.index) for b in s.bricks} for s in p.stands] == ref
    # The order inside a stand respects support and left neighbours too.
    wall = build_wall(bp, cfg)
    built: set[tuple[int, int]] = set()
    for b in p.order:
        assert b.index == 0 or (b.layer, b.index - 1) in built
        assert all((b.layer - 1, j) in built for j in range(int(wall.need[b.layer, b.index])))
        built.add((b.layer, b.index))
    assert len(built) == bp.n_bricks


@pytest.mark.parametrize("cfg", [PlannerConfig(), PlannerConfig(gap=0.06)])
def test_five_layer_plans_build_every_brick_by_the_rules_and_beat_greedy(
    cfg: PlannerConfig,
) -> None:
    rng = np.random.default_rng(99)
    for _ in range(30):
        bp = random_blueprint(rng)
        wall = build_wall(bp, cfg)
        opt, gr = optimal_plan(wall), greedy_plan(wall)
        _assert_plan_obeys_rules(bp, cfg, opt)
        _assert_plan_obeys_rules(bp, cfg, gr)
        assert (opt.n_stands, opt.distance) <= (gr.n_stands, gr.distance + 1e-9)


def test_greedy_takes_the_stand_that_builds_most() -> None:
    bp = random_blueprint(3)
    cfg = PlannerConfig()
    p = greedy_plan(build_wall(bp, cfg))
    # First stand: no other stand builds more from an empty wall.
    first = len(p.stands[0].bricks)
    wall = build_wall(bp, cfg)
    others = [len(replay(bp, cfg, [float(x)])[0]) for x in wall.stands]
    assert first == max(others)


def test_greedy_can_be_worse_than_optimal() -> None:
    rng = np.random.default_rng(2020)
    walls = [build_wall(random_blueprint(rng)) for _ in range(40)]
    gaps = [
        (greedy_plan(w).n_stands, greedy_plan(w).distance)
        > (optimal_plan(w).n_stands, optimal_plan(w).distance + 1e-9)
        for w in walls
    ]
    assert any(gaps)


def test_unreachable_brick_is_a_clear_error() -> None:
    with pytest.raises(PlanningError, match="out of reach of every stand"):
        build_wall(random_blueprint(1), PlannerConfig(reach=0.3))


@pytest.mark.parametrize(
    ("layers", "cfg", "n"),
    [(3, PlannerConfig(reach=0.6, stand_offset=0.6), 6), (4, PlannerConfig(), 4)],
)
def test_search_is_exact_where_the_optimum_drives_back_to_a_stand(
    layers: int, cfg: PlannerConfig, n: int
) -> None:
    rng = np.random.default_rng(4242 + layers)
    found = 0
    for _ in range(3000):
        bp = random_blueprint(rng, layers)
        got = optimal_plan(build_wall(bp, cfg))
        xs = [s.x for s in got.stands]
        if len(set(xs)) == len(xs):
            continue
        best_b, best_d = exhaustive(bp, cfg)
        assert (got.n_stands, got.distance) == (best_b, pytest.approx(best_d, abs=1e-9))
        found += 1
        if found == n:
            break
    assert found == n
