"""Foxglove well-known message types, mirrored field for field.

Schema names are Foxglove's own (`foxglove.PointCloud`, …), so a recording written as JSON with
these schema names opens in Foxglove as it is. `tests/runtime/test_foxglove_schemas.py` checks
the fields against the definitions shipped by the `foxglove-sdk` package.
"""

from __future__ import annotations

import enum

import msgspec
import numpy as np

from .messages import Message, Pose, Quaternion, Time, Vector3


class NumericType(enum.IntEnum):
    UNKNOWN = 0
    UINT8 = 1
    INT8 = 2
    UINT16 = 3
    INT16 = 4
    UINT32 = 5
    INT32 = 6
    FLOAT32 = 7
    FLOAT64 = 8


_NUMPY_OF = {
    NumericType.UINT8: np.uint8,
    NumericType.INT8: np.int8,
    NumericType.UINT16: np.uint16,
    NumericType.INT16: np.int16,
    NumericType.UINT32: np.uint32,
    NumericType.INT32: np.int32,
    NumericType.FLOAT32: np.float32,
    NumericType.FLOAT64: np.float64,
}


class LogLevel(enum.IntEnum):
    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


class Color(msgspec.Struct, kw_only=True):
    r: float = 1.0
    g: float = 1.0
    b: float = 1.0
    a: float = 1.0


class Point3(msgspec.Struct, kw_only=True):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Duration(msgspec.Struct, kw_only=True):
    sec: int = 0
    nsec: int = 0


class KeyValuePair(msgspec.Struct, kw_only=True):
    key: str = ""
    value: str = ""


class PackedElementField(msgspec.Struct, kw_only=True):
    name: str
    offset: int
    type: NumericType


# The bulk data of clouds and images decodes zero-copy, as a read-only view into the received
# payload (msgspec's `memoryview` support): a 1 MB cloud would otherwise be copied once more on
# every receive. Build messages with bytes or a memoryview; read them with np.frombuffer,
# bytes(...), len(...), slicing, or == against bytes.
Payload = memoryview
EMPTY = memoryview(b"")


class PointCloud(Message):
    __schema__ = "foxglove.PointCloud"
    timestamp: Time = msgspec.field(default_factory=Time)
    frame_id: str = ""
    pose: Pose = msgspec.field(default_factory=Pose)
    point_stride: int = 0
    fields: list[PackedElementField] = msgspec.field(default_factory=list)
    data: Payload = EMPTY

    @classmethod
    def from_array(
        cls, points: np.ndarray, timestamp: Time, frame_id: str, pose: Pose | None = None
    ) -> PointCloud:
        """Pack a structured numpy array (one field per named column) into a point cloud."""
        if points.dtype.names is None:
            raise ValueError("from_array needs a structured array, e.g. dtype [('x','<f4'),…]")
        kinds = {np.dtype(v): k for k, v in _NUMPY_OF.items()}
        fields = []
        for name in points.dtype.names:
            dt, off = points.dtype.fields[name][:2]
            fields.append(
                PackedElementField(name=name, offset=off, type=kinds[dt.newbyteorder("=")])
            )
        return cls(
            timestamp=timestamp,
            frame_id=frame_id,
            pose=pose or Pose(),
            point_stride=points.dtype.itemsize,
            fields=fields,
            data=np.ascontiguousarray(points).tobytes(),
        )

    def to_array(self) -> np.ndarray:
        """The points as a structured numpy array (zero-copy view of `data`)."""
        dtype = np.dtype(
            {
                "names": [f.name for f in self.fields],
                "formats": [np.dtype(_NUMPY_OF[f.type]).newbyteorder("<") for f in self.fields],
                "offsets": [f.offset for f in self.fields],
                "itemsize": self.point_stride,
            }
        )
        if self.point_stride <= 0 or len(self.data) % self.point_stride:
            raise ValueError(
                f"point cloud data of {len(self.data)} bytes is not a multiple of stride {self.point_stride}"
            )
        return np.frombuffer(self.data, dtype=dtype)


class CompressedImage(Message):
    __schema__ = "foxglove.CompressedImage"
    timestamp: Time = msgspec.field(default_factory=Time)
    frame_id: str = ""
    data: Payload = EMPTY
    format: str = "jpeg"


class RawImage(Message):
    __schema__ = "foxglove.RawImage"
    timestamp: Time = msgspec.field(default_factory=Time)
    frame_id: str = ""
    width: int = 0
    height: int = 0
    encoding: str = "rgb8"
    step: int = 0
    data: Payload = EMPTY


class FrameTransform(Message):
    __schema__ = "foxglove.FrameTransform"
    timestamp: Time = msgspec.field(default_factory=Time)
    parent_frame_id: str = ""
    child_frame_id: str = ""
    translation: Vector3 = msgspec.field(default_factory=Vector3)
    rotation: Quaternion = msgspec.field(default_factory=Quaternion)


class CubePrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    size: Vector3 = msgspec.field(default_factory=Vector3)
    color: Color = msgspec.field(default_factory=Color)


class SpherePrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    size: Vector3 = msgspec.field(default_factory=Vector3)
    color: Color = msgspec.field(default_factory=Color)


class ArrowPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    shaft_length: float = 1.0
    shaft_diameter: float = 0.05
    head_length: float = 0.2
    head_diameter: float = 0.1
    color: Color = msgspec.field(default_factory=Color)


class CylinderPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    size: Vector3 = msgspec.field(default_factory=Vector3)
    bottom_scale: float = 1.0
    top_scale: float = 1.0
    color: Color = msgspec.field(default_factory=Color)


class LinePrimitive(msgspec.Struct, kw_only=True):
    type: int = 0  # 0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST
    pose: Pose = msgspec.field(default_factory=Pose)
    thickness: float = 0.02
    scale_invariant: bool = False
    points: list[Point3] = msgspec.field(default_factory=list)
    color: Color = msgspec.field(default_factory=Color)
    colors: list[Color] = msgspec.field(default_factory=list)
    indices: list[int] = msgspec.field(default_factory=list)


class TriangleListPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    points: list[Point3] = msgspec.field(default_factory=list)
    color: Color = msgspec.field(default_factory=Color)
    colors: list[Color] = msgspec.field(default_factory=list)
    indices: list[int] = msgspec.field(default_factory=list)


class TextPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    billboard: bool = True
    font_size: float = 12.0
    scale_invariant: bool = True
    color: Color = msgspec.field(default_factory=Color)
    text: str = ""


class ModelPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose = msgspec.field(default_factory=Pose)
    scale: Vector3 = msgspec.field(default_factory=lambda: Vector3(x=1.0, y=1.0, z=1.0))
    color: Color = msgspec.field(default_factory=Color)
    override_color: bool = False
    url: str = ""
    media_type: str = ""
    data: bytes = b""


class SceneEntity(msgspec.Struct, kw_only=True):
    timestamp: Time = msgspec.field(default_factory=Time)
    frame_id: str = ""
    id: str = ""
    lifetime: Duration = msgspec.field(default_factory=Duration)
    frame_locked: bool = False
    metadata: list[KeyValuePair] = msgspec.field(default_factory=list)
    arrows: list[ArrowPrimitive] = msgspec.field(default_factory=list)
    cubes: list[CubePrimitive] = msgspec.field(default_factory=list)
    spheres: list[SpherePrimitive] = msgspec.field(default_factory=list)
    cylinders: list[CylinderPrimitive] = msgspec.field(default_factory=list)
    lines: list[LinePrimitive] = msgspec.field(default_factory=list)
    triangles: list[TriangleListPrimitive] = msgspec.field(default_factory=list)
    texts: list[TextPrimitive] = msgspec.field(default_factory=list)
    models: list[ModelPrimitive] = msgspec.field(default_factory=list)


class SceneEntityDeletion(msgspec.Struct, kw_only=True):
    timestamp: Time = msgspec.field(default_factory=Time)
    type: int = 0  # 0 MATCHING_ID, 1 ALL
    id: str = ""


class SceneUpdate(Message):
    __schema__ = "foxglove.SceneUpdate"
    deletions: list[SceneEntityDeletion] = msgspec.field(default_factory=list)
    entities: list[SceneEntity] = msgspec.field(default_factory=list)


class Log(Message):
    __schema__ = "foxglove.Log"
    timestamp: Time = msgspec.field(default_factory=Time)
    level: LogLevel = LogLevel.INFO
    message: str = ""
    name: str = ""
    file: str = ""
    line: int = 0
