"""Blueprint parsing (errors name file:line:col) and the random blueprint generator."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from services.planning.blueprint import (
    layer_orderings,
    load_blueprint,
    parse_blueprint,
    random_blueprint,
)
from services.planning.errors import BlueprintError
from services.vocab import BrickType

pytestmark = pytest.mark.timeout(30)

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
R, G, B = BrickType.RED, BrickType.GREEN, BrickType.BLUE


@pytest.mark.parametrize("path", sorted((ROOT / "configs/blueprints").glob("*.txt")), ids=str)
def test_every_shipped_blueprint_parses_to_five_valid_layers(path: Path) -> None:
    bp = load_blueprint(path)
    assert len(bp.layers) == 5
    assert all(Counter(layer) == {R: 4, G: 2, B: 1} for layer in bp.layers)


def test_first_line_is_the_top_layer() -> None:
    text = "B R R R R G G\n" + "R R R R G G B\n" * 4
    bp = parse_blueprint(text)
    assert bp.layers[-1] == (B, R, R, R, R, G, G)
    assert bp.layers[0] == (R, R, R, R, G, G, B)


def test_text_form_round_trips() -> None:
    bp = random_blueprint(7)
    assert parse_blueprint(bp.to_text()) == bp


def test_comments_and_blank_lines_are_ignored() -> None:
    text = "# top\n\n" + "R R R R G G B  # a layer\n" * 5
    assert len(parse_blueprint(text).layers) == 5


@pytest.mark.parametrize(
    ("name", "line", "col", "words"),
    [
        ("bad_token.txt", 2, 9, "unknown brick token 'X' (expected R, G or B)"),
        ("bad_count.txt", 3, 1, "layer has 8 bricks, expected 7"),
        ("bad_composition.txt", 4, 3, "layer is 3R 3G 1B, expected 4R 2G 1B"),
        ("bad_layers.txt", 4, 1, "blueprint has 4 layers, expected 5"),
        ("bad_empty.txt", 2, 1, "blueprint has no layers"),
    ],
)
def test_bad_blueprint_error_names_file_line_and_column(
    name: str, line: int, col: int, words: str
) -> None:
    path = DATA / name
    with pytest.raises(BlueprintError) as info:
        load_blueprint(path)
    assert str(info.value) == f"{path}:{line}:{col}: {words}"
    assert info.value.exit_code == 2


def test_missing_file_is_a_blueprint_error(tmp_path: Path) -> None:
    with pytest.raises(BlueprintError, match="cannot read blueprint"):
        load_blueprint(tmp_path / "nope.txt")


def test_there_are_105_layer_orderings() -> None:
    orderings = layer_orderings()
    assert len(orderings) == 105 == len(set(orderings))


def test_random_blueprint_is_reproducible_from_its_seed() -> None:
    assert random_blueprint(2020) == random_blueprint(2020)
    assert random_blueprint(2020) != random_blueprint(2021)


def test_random_layers_are_uniform_over_the_105_orderings() -> None:
    rng = np.random.default_rng(5)
    counts = Counter(layer for _ in range(4200) for layer in random_blueprint(rng).layers)
    assert set(counts) == set(layer_orderings())
    expected = 4200 * 5 / 105
    chi2 = sum((c - expected) ** 2 / expected for c in counts.values())
    # 104 degrees of freedom: the 99.9th percentile of chi-square is about 157.
    assert chi2 < 157
