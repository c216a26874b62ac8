from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest


def colour_of(i: int) -> tuple[int, int, int]:
    return (20 * i % 256, 255 - 20 * i % 256, 128)


@pytest.fixture
def video(tmp_path: Path) -> Path:
    """An MJPG file of 5 flat-coloured 64x48 frames, frame i in colour_of(i)."""
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    assert w.isOpened()
    for i in range(5):
        w.write(np.full((48, 64, 3), colour_of(i), np.uint8))
    w.release()
    return path


@pytest.fixture
def depth_seq(tmp_path: Path) -> str:
    """A 16-bit PNG sequence of 5 frames, frame i at 1000 + 100 i millimetres."""
    d = tmp_path / "depth"
    d.mkdir()
    for i in range(5):
        cv2.imwrite(str(d / f"depth_{i:04d}.png"), np.full((48, 64), 1000 + 100 * i, np.uint16))
    return str(d / "depth_%04d.png")
