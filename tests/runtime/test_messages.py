"""Messages: schema names, msgpack/JSON codecs, JSON Schema, Foxglove types field for field."""

import ast
import json
from pathlib import Path

import foxglove
import numpy as np
import pytest

from runtime import DecodeError, Message
from runtime import foxglove as fx
from runtime.messages import Time, decode, encode, encode_json, json_schema, lookup, msgpack_to_json

pytestmark = pytest.mark.timeout(30)


class Sample(Message):
    __schema__ = "test.messages.Sample"
    a: int
    b: list[float] = []
    raw: bytes = b""


def test_schema_name_is_registered_and_round_trips_both_codecs():
    m = Sample(a=1, b=[1.5], raw=b"\x00\x01")
    assert lookup("test.messages.Sample") is Sample
    assert decode(encode(m), "application/msgpack;test.messages.Sample", Sample) == m
    assert decode(encode_json(m), "application/json;test.messages.Sample", Sample) == m
    assert json.loads(msgpack_to_json(encode(m))) == json.loads(encode_json(m))


def test_wrong_schema_and_garbage_raise_decode_error():
    with pytest.raises(DecodeError, match="schema mismatch"):
        decode(encode(Sample(a=1)), "application/msgpack;other.Type", Sample)
    with pytest.raises(DecodeError):
        decode(b"\xc1", "application/msgpack", Sample)
    with pytest.raises(DecodeError, match="unsupported encoding"):
        decode(b"x", "text/plain", Sample)


def test_time_from_seconds():
    t = Time.from_seconds(12.9999999999)
    assert (t.sec, t.nsec) == (13, 0)
    assert Time.from_seconds(1.5).to_ns() == 1_500_000_000


def test_json_schema_is_inlined_and_titled():
    s = json_schema(fx.PointCloud)
    assert s["title"] == "foxglove.PointCloud"
    assert "$ref" not in json.dumps(s)
    assert s["properties"]["timestamp"]["properties"]["sec"]["type"] == "integer"
    assert s["properties"]["data"]["contentEncoding"] == "base64"


def _sdk_fields() -> dict[str, list[str]]:
    stub = Path(foxglove.__file__).parent / "_foxglove_py" / "messages.pyi"
    out = {}
    for node in ast.parse(stub.read_text()).body:
        if isinstance(node, ast.ClassDef):
            for f in node.body:
                if isinstance(f, ast.FunctionDef) and f.name == "__new__":
                    out[node.name] = [a.arg for a in f.args.kwonlyargs]
    return out


MIRRORED = [
    "PointCloud",
    "PackedElementField",
    "CompressedImage",
    "RawImage",
    "FrameTransform",
    "SceneUpdate",
    "SceneEntity",
    "SceneEntityDeletion",
    "CubePrimitive",
    "SpherePrimitive",
    "ArrowPrimitive",
    "CylinderPrimitive",
    "LinePrimitive",
    "TriangleListPrimitive",
    "TextPrimitive",
    "ModelPrimitive",
    "Log",
    "Color",
    "Point3",
    "KeyValuePair",
]


@pytest.mark.parametrize("name", MIRRORED)
def test_foxglove_types_match_the_sdk_field_for_field(name):
    import msgspec

    ours = [f.name for f in msgspec.structs.fields(getattr(fx, name))]
    assert ours == _sdk_fields()[name]


def test_point_cloud_packs_and_unpacks_structured_arrays():
    pts = np.zeros(5, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("ring", "<u2")])
    pts["x"] = np.arange(5)
    pc = fx.PointCloud.from_array(pts, Time(sec=1), "lidar")
    assert pc.point_stride == 14
    assert [f.type for f in pc.fields] == [7, 7, 7, 3]
    back = decode(encode(pc), "application/msgpack;foxglove.PointCloud", fx.PointCloud).to_array()
    assert np.array_equal(back["x"], pts["x"])


def test_cloud_and_image_data_decode_zero_copy_and_compare_as_bytes():
    img = fx.CompressedImage(
        timestamp=Time(sec=2), frame_id="cam", data=b"\xff\xd8jpeg", format="jpeg"
    )
    wire = encode(img)
    back = decode(wire, "application/msgpack;foxglove.CompressedImage", fx.CompressedImage)
    assert isinstance(back.data, memoryview) and back.data.obj is wire  # a view, not a copy
    assert back.data == b"\xff\xd8jpeg" and bytes(back.data) == b"\xff\xd8jpeg"
    assert back == img  # equal to the message that was sent with bytes
    j = decode(
        msgpack_to_json(wire), "application/json;foxglove.CompressedImage", fx.CompressedImage
    )
    assert j.data == b"\xff\xd8jpeg"  # replayed JSON (base64) decodes to the same


def test_allocator_tuning_is_taken_on_glibc():
    import platform

    from runtime.memory import tune_malloc

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt is glibc's")
    assert tune_malloc() is True
