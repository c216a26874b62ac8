"""Decoding Foxglove image messages into arrays, with a reason instead of an exception."""

from __future__ import annotations

import cv2
import numpy as np

from runtime.foxglove import CompressedImage, RawImage

_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}


def decode_rgb(msg: CompressedImage | RawImage) -> tuple[np.ndarray | None, str | None]:
    """(RGB uint8 HxWx3, None) or (None, reason)."""
    if isinstance(msg, CompressedImage):
        if not msg.data:
            return None, "empty_image"
        bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            return None, "undecodable_image"
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None
    ch = _CHANNELS.get(msg.encoding)
    if ch is None:
        return None, "unsupported_encoding"
    step = msg.step or msg.width * ch
    if msg.width <= 0 or msg.height <= 0 or step < msg.width * ch:
        return None, "wrong_shape"
    if len(msg.data) < step * msg.height:
        return None, "truncated_image"
    rows = np.frombuffer(msg.data, np.uint8, step * msg.height).reshape(msg.height, step)
    img = rows[:, : msg.width * ch].reshape(msg.height, msg.width, ch)
    code = {
        "bgr8": cv2.COLOR_BGR2RGB,
        "rgba8": cv2.COLOR_RGBA2RGB,
        "bgra8": cv2.COLOR_BGRA2RGB,
        "mono8": cv2.COLOR_GRAY2RGB,
    }.get(msg.encoding)
    return (cv2.cvtColor(img, code) if code is not None else img.copy()), None


def decode_depth(msg: RawImage) -> tuple[np.ndarray | None, str | None]:
    """(float32 metres HxW with 0 = hole, None) or (None, reason). 16UC1 is millimetres."""
    dtype = {"16UC1": np.dtype("<u2"), "32FC1": np.dtype("<f4")}.get(msg.encoding)
    if dtype is None:
        return None, "unsupported_depth_encoding"
    step = msg.step or msg.width * dtype.itemsize
    if msg.width <= 0 or msg.height <= 0 or step < msg.width * dtype.itemsize:
        return None, "wrong_depth_shape"
    if len(msg.data) < step * msg.height:
        return None, "truncated_depth"
    rows = np.frombuffer(msg.data, np.uint8, step * msg.height).reshape(msg.height, step)
    d = rows[:, : msg.width * dtype.itemsize].copy().view(dtype).reshape(msg.height, msg.width)
    if dtype.kind == "u":
        return d.astype(np.float32) * 0.001, None
    return np.nan_to_num(d.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0), None
