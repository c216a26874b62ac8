"""The paper's exact problem, where S is a subset of P: each candidate stand used at most once.

Driving back to a stand can save stands or metres (in about one blueprint in ten, see the
benchmark), and some blueprints cannot be built at all without it, so `build_order.py`
allows it. This module answers the stricter question, to compare with the paper. If the unrestricted optimum visits no stand twice it is also optimal
here; otherwise a branch-and-bound search over stand sequences runs, bounded below by the
fewest stands still needed with revisits allowed (memoised over what is built). Proving that
no revisit-free sequence exists at all would mean exhausting every sequence, so the search
is limited to `extra` stands more than the unrestricted optimum: exact within that limit.
"""

from __future__ import annotations

from functools import cache

from .build_order import BuildPlan, optimal_sequence, plan_from_sequence
from .errors import PlanningError
from .wall import Wall, closure

_EPS = 1e-9


def optimal_no_revisit_sequence(wall: Wall, extra: int = 2) -> list[int]:
    """Stand indices of the best sequence using each stand once (min |S|, then d_S), among
    those with at most `extra` stands more than the unrestricted optimum."""
    seq = optimal_sequence(wall)
    if len(set(seq)) == len(seq):
        return seq
    limit = len(seq) + extra
    x = [float(v) for v in wall.stands]
    n_stands = len(x)

    @cache
    def step(counts: tuple[int, ...], s: int) -> tuple[int, ...]:
        return closure(wall, counts, s)

    @cache
    def stands_left(counts: tuple[int, ...]) -> int:
        """Fewest stands to finish from `counts`, revisits allowed (a lower bound here)."""
        if counts == wall.full:
            return 0
        nxt = {step(counts, s) for s in range(n_stands)} - {counts}
        return 1 + min(stands_left(c) for c in nxt)

    best: list = [None, None]  # (n_stands, distance), sequence

    def better(b: int, d: float) -> bool:
        return best[0] is None or b < best[0][0] or (b == best[0][0] and d < best[0][1] - _EPS)

    def dfs(counts: tuple[int, ...], seq: list[int], used: int, d: float) -> None:
        if counts == wall.full:
            if better(len(seq), d):
                best[0], best[1] = (len(seq), d), list(seq)
            return
        if len(seq) + stands_left(counts) > limit or not better(len(seq) + stands_left(counts), d):
            return
        last = seq[-1] if seq else None
        for s in range(n_stands):
            if used >> s & 1:
                continue
            nxt = step(counts, s)
            if nxt == counts:
                continue
            d2 = d + (abs(x[s] - x[last]) if last is not None else 0.0)
            if not better(len(seq) + 1 + stands_left(nxt), d2):
                continue
            seq.append(s)
            dfs(nxt, seq, used | 1 << s, d2)
            seq.pop()

    dfs(tuple(0 for _ in wall.bricks), [], 0, 0.0)
    if best[1] is None:
        # Happens: e.g. only the leftmost stand reaches the first brick of two layers, and
        # the upper one waits for a brick that only a stand further right reaches.
        raise PlanningError(
            f"no sequence of at most {limit} stands that uses each stand once builds this wall"
        )
    return best[1]


def optimal_no_revisit_plan(wall: Wall, extra: int = 2) -> BuildPlan:
    seq = optimal_no_revisit_sequence(wall, extra)
    return plan_from_sequence(wall, "optimal-no-revisit", seq)
