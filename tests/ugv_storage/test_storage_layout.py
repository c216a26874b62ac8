"""Storage layout core: bins to belt positions and back."""

from __future__ import annotations

import pytest

from services.ugv_storage.layout import StorageLayout

pytestmark = pytest.mark.timeout(10)


def test_the_middle_bin_is_in_reach_at_the_reach_position_and_bins_are_a_pitch_apart() -> None:
    lay = StorageLayout(reach=(0.0, 0.1, -0.1))
    assert lay.belt_position(1, 2) == pytest.approx(0.1)
    assert [lay.belt_position(0, b) for b in range(5)] == pytest.approx(
        [0.41, 0.205, 0, -0.205, -0.41]
    )


def test_bin_in_reach_inverts_belt_position_and_says_minus_one_between_bins() -> None:
    lay = StorageLayout()
    for c in range(3):
        for b in range(5):
            assert lay.bin_in_reach(c, lay.belt_position(c, b)) == b
    assert lay.bin_in_reach(0, 0.1) == -1


@pytest.mark.parametrize(
    ("c", "b", "msg"),
    [(3, 0, "compartment 3 outside 0..2"), (0, 5, "bin 5 outside 0..4"), (-1, 0, "compartment -1")],
)
def test_indices_outside_the_storage_are_refused(c: int, b: int, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        StorageLayout().belt_position(c, b)
