"""What both simulated worlds share: seeded fault rolls and the truth file."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from runtime import BrickworkError


class ProtectiveStop(BrickworkError):
    """The arm stopped itself (a collision); every motion is refused until it is recovered.
    Named as drivers.ur.errors.ProtectiveStop: the machine reacts to the class name."""


class Unreachable(BrickworkError):
    """A target the device cannot reach (a bin that is not in front of the arm...)."""


class Faults:
    """Outcomes drawn from (seed, what, which): a retried action sees the same dice."""

    def __init__(self, seed: int, rates: dict[str, float]) -> None:
        self.seed = seed
        self.rates = rates

    def roll(self, kind: str, *key: Any) -> float:
        h = hashlib.blake2b(repr((self.seed, kind, key)).encode(), digest_size=8).digest()
        return int.from_bytes(h, "big") / 2**64

    def hit(self, kind: str, *key: Any) -> bool:
        return self.roll(kind, *key) < self.rates.get(kind, 0.0)


def write_truth(path: Path | None, data: dict[str, Any]) -> None:
    """Replace the truth file atomically: a reader never sees half of it."""
    if path is None:
        return
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, sort_keys=True))
    os.replace(tmp, path)
