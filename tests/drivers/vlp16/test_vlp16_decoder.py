"""The numpy VLP-16 decoder against ground truth and against velodyne-decoder."""

from __future__ import annotations

import numpy as np
import pytest
import velodyne_decoder as vd
import vlp16_synth as synth

from drivers.vlp16 import decoder as d

pytestmark = pytest.mark.timeout(60)


def test_a_wall_at_4_m_decodes_at_4_m_with_all_16_rings() -> None:
    pts = d.decode(d.as_packets(synth.packets(20)))
    assert len(pts) > 1000
    np.testing.assert_allclose(pts["x"], synth.WALL_X, atol=0.003)  # 2 mm range quantum
    assert sorted(set(pts["ring"].tolist())) == list(range(16))
    laser = np.argsort(d.VERTICAL_DEG)[pts["ring"]]  # the encoder sets reflectivity 10 * laser id
    np.testing.assert_allclose(pts["intensity"], (10 * laser) % 256)


def test_point_times_follow_the_firing_schedule() -> None:
    pts = d.decode(d.as_packets(synth.packets(3)))
    # 16 firings 2.304 us apart, sequences 55.296 us apart, packets 12 blocks apart.
    assert pts["time"].min() == pytest.approx(0.0, abs=1e-9)
    assert pts["time"].max() == pytest.approx(
        (2 * 12 * 110.592 + 11 * 110.592 + 55.296 + 15 * 2.304) * 1e-6, abs=1e-6
    )  # stamps are whole us


def test_zero_range_returns_are_dropped() -> None:
    pts = d.decode(d.as_packets(synth.packets(300, start_deg=0.0)))
    # The synthetic wall covers |azimuth| < 60 deg only; nothing behind the sensor.
    assert np.all(pts["x"] > 0)


@pytest.mark.parametrize("size", [0, 100, 1205, 1207, 1248])
def test_wrong_sizes_are_rejected_with_a_reason(size: int) -> None:
    with pytest.raises(d.PacketError) as info:
        d.check(bytes(size))
    assert info.value.reason == "wrong size"


def test_a_corrupt_block_flag_is_rejected() -> None:
    pkt = bytearray(synth.packets(1)[0])
    pkt[500:502] = b"\x00\x00"  # flag of block 5
    with pytest.raises(d.PacketError, match="bad block flag"):
        d.check(bytes(pkt))


def test_dual_return_packets_decode_both_returns_at_the_same_times() -> None:
    pts = d.decode(d.as_packets(synth.packets(4, mode=0x39)))
    near = pts[pts["x"] < synth.WALL_X + 0.1]
    far = pts[pts["x"] >= synth.WALL_X + 0.1]
    assert len(near) == len(far) > 0
    np.testing.assert_allclose(np.sort(near["time"]), np.sort(far["time"]), atol=1e-9)


def test_agrees_with_velodyne_decoder_point_for_point() -> None:
    raw = synth.revolution_packets(2.5, start_deg=10.0)
    mine = d.decode(d.as_packets(raw))
    dec = vd.StreamDecoder(vd.Config(model=vd.Model.VLP16))
    theirs = []
    for i, pkt in enumerate(raw):
        res = dec.decode(i * 1.327e-3, pkt)
        if res is not None:
            theirs.append(res[1])
    res = dec.finish()
    if res is not None:
        theirs.append(res[1])
    ref = np.concatenate(theirs)  # columns: x y z intensity time column ring return_type
    assert len(ref) == len(mine)
    # Match by (ring, rounded position): both decoders see the same firings.
    mine_sorted = mine[np.lexsort((mine["y"], mine["ring"]))]
    ref_sorted = ref[np.lexsort((ref[:, 1], ref[:, 6]))]
    np.testing.assert_array_equal(mine_sorted["ring"], ref_sorted[:, 6].astype(int))
    xyz = np.stack([mine_sorted["x"], mine_sorted["y"], mine_sorted["z"]], axis=1)
    np.testing.assert_allclose(xyz, ref_sorted[:, :3], atol=0.005)
    np.testing.assert_allclose(mine_sorted["intensity"], ref_sorted[:, 3])
