"""UGV blueprints: parsing the competition's text form and drawing random ones.

The text form is one line per layer, top layer first, tokens `R G B` separated by spaces
(MBZIRC 2020 organisers' form, as the teams' parsers read it). In memory, layers are stored
bottom first, since that is the order they are built in.
"""

from __future__ import annotations

import itertools
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.vocab import LAYER_COMPOSITION, UGV_WALL_LAYERS, BrickType

from .errors import BlueprintError

_COLOUR_TOKENS = {t.value: t for t in LAYER_COMPOSITION}
_LAYER_LEN = sum(LAYER_COMPOSITION.values())


@dataclass(frozen=True, slots=True)
class Blueprint:
    """The colour segment of the UGV wall. `layers[0]` is the bottom layer."""

    layers: tuple[tuple[BrickType, ...], ...]

    def to_text(self) -> str:
        """The competition text form (top layer first), one line per layer."""
        return "".join(" ".join(b.value for b in layer) + "\n" for layer in reversed(self.layers))

    @property
    def n_bricks(self) -> int:
        return sum(len(layer) for layer in self.layers)


def parse_blueprint(
    text: str,
    source: str = "<blueprint>",
    *,
    n_layers: int | None = UGV_WALL_LAYERS,
) -> Blueprint:
    """Parse the text form. Blank lines and `#` comments are ignored.

    Every layer must be a permutation of `LAYER_COMPOSITION` (4R + 2G + 1B); `n_layers=None`
    accepts any positive number of layers (small walls for tests and experiments).
    Raises BlueprintError naming file, line and column.
    """
    rows: list[tuple[int, tuple[BrickType, ...]]] = []
    last_line = 1
    for lineno, raw in enumerate(text.splitlines(), start=1):
        last_line = lineno
        line = raw.split("#", 1)[0]
        if not line.strip():
            continue
        tokens: list[BrickType] = []
        for m in re.finditer(r"\S+", line):
            tok, col = m.group(), m.start() + 1
            kind = _COLOUR_TOKENS.get(tok)
            if kind is None:
                raise BlueprintError(
                    source, lineno, col, f"unknown brick token {tok!r} (expected R, G or B)"
                )
            tokens.append(kind)
        if len(tokens) != _LAYER_LEN:
            col = len(line) - len(line.lstrip()) + 1
            raise BlueprintError(
                source, lineno, col, f"layer has {len(tokens)} bricks, expected {_LAYER_LEN}"
            )
        counts = Counter(tokens)
        if counts != Counter(LAYER_COMPOSITION):
            col = len(line) - len(line.lstrip()) + 1
            got = " ".join(f"{counts.get(t, 0)}{t.value}" for t in LAYER_COMPOSITION)
            want = " ".join(f"{n}{t.value}" for t, n in LAYER_COMPOSITION.items())
            raise BlueprintError(source, lineno, col, f"layer is {got}, expected {want}")
        rows.append((lineno, tuple(tokens)))
    if not rows:
        raise BlueprintError(source, last_line, 1, "blueprint has no layers")
    if n_layers is not None and len(rows) != n_layers:
        where = rows[-1][0] if len(rows) > n_layers else last_line
        raise BlueprintError(
            source, where, 1, f"blueprint has {len(rows)} layers, expected {n_layers}"
        )
    return Blueprint(tuple(layer for _, layer in reversed(rows)))


def load_blueprint(path: str | Path, *, n_layers: int | None = UGV_WALL_LAYERS) -> Blueprint:
    """Read and parse a blueprint file; an unreadable file is a BlueprintError too."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else type(e).__name__
        raise BlueprintError(str(p), 1, 1, f"cannot read blueprint: {reason}") from None
    return parse_blueprint(text, str(p), n_layers=n_layers)


def layer_orderings() -> list[tuple[BrickType, ...]]:
    """All distinct orderings of one layer's bricks, sorted (105 for 4R + 2G + 1B)."""
    bag = [t for t, n in LAYER_COMPOSITION.items() for _ in range(n)]
    return sorted(set(itertools.permutations(bag)))


_ORDERINGS = layer_orderings()


def random_blueprint(rng: np.random.Generator | int, n_layers: int = UGV_WALL_LAYERS) -> Blueprint:
    """Each layer an independent ordering drawn uniformly from the 105 (as the teams drew them)."""
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    picks = gen.integers(0, len(_ORDERINGS), size=n_layers)
    return Blueprint(tuple(_ORDERINGS[int(i)] for i in picks))
