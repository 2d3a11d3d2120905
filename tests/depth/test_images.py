"""Depth-image decoders (io/images.py) on messages built in memory with both typestores."""

from __future__ import annotations

import io
import struct
from typing import Any

import numpy as np
import pytest
from PIL import Image

from lasermap_cli.errors import LogError
from lasermap_cli.io.images import (
    decode_camera_info,
    decode_compressed_depth,
    decode_depth_image,
)
from tests.io.logs_factory import TS1, TS2, header

STAMP = 1_700_000_001.5
H, W = 5, 7


def _depth_m() -> np.ndarray:
    """A depth pattern in metres with holes (NaN) in known places."""
    d = (0.5 + 0.001 * np.arange(H * W, dtype=np.float64)).reshape(H, W)
    d[1, 2] = np.nan
    d[4, 6] = np.nan
    return d


def _image(ts: Any, raw: np.ndarray, encoding: str, *, bigendian: bool, pad: int = 0) -> Any:
    h, w = raw.shape
    order = ">" if bigendian else "<"
    rows = raw.astype(raw.dtype.newbyteorder(order)).tobytes()
    row = w * raw.dtype.itemsize
    data = b"".join(rows[i * row : (i + 1) * row] + b"\xee" * pad for i in range(h))
    return ts.types["sensor_msgs/msg/Image"](
        header=header(ts, STAMP, "/depth_optical"),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=int(bigendian),
        step=row + pad,
        data=np.frombuffer(data, dtype=np.uint8).copy(),
    )


@pytest.mark.parametrize("ts", [TS1, TS2], ids=["ros1", "ros2"])
@pytest.mark.parametrize("bigendian", [False, True], ids=["le", "be"])
@pytest.mark.parametrize("pad", [0, 3])
@pytest.mark.parametrize("encoding", ["16UC1", "mono16", "32FC1"])
def test_raw_depth_every_encoding(ts: Any, bigendian: bool, pad: int, encoding: str) -> None:
    d = _depth_m()
    if encoding == "32FC1":
        raw = d.astype(np.float32)
        raw[0, 0] = 0.0  # zero is no return, as NaN is
        metres = raw.astype(np.float64)
    else:
        raw = np.nan_to_num(np.round(d * 1000.0), nan=0.0).astype(np.uint16)
        metres = raw * 1e-3
    expected = np.where(raw == 0, np.nan, metres)
    img = decode_depth_image(_image(ts, raw, encoding, bigendian=bigendian, pad=pad))
    assert img.frame_id == "depth_optical"
    assert img.stamp == pytest.approx(STAMP, abs=1e-9)
    assert img.depth.dtype == np.float32 and img.shape == (H, W)
    np.testing.assert_array_equal(np.isnan(img.depth), np.isnan(expected))
    np.testing.assert_allclose(img.depth, expected, rtol=1e-6, equal_nan=True)


def test_raw_depth_errors() -> None:
    raw = np.ones((H, W), np.uint16)
    with pytest.raises(LogError, match=r"encoding 'rgb8' is not depth .*16UC1/mono16 in mm"):
        decode_depth_image(_image(TS2, raw, "rgb8", bigendian=False))
    msg = _image(TS2, raw, "16UC1", bigendian=False)
    msg.data = msg.data[:-5]
    with pytest.raises(LogError, match=r"bytes with step 14 cannot hold 5 rows of 14 bytes"):
        decode_depth_image(msg)


def _png_bytes(raw: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(raw.astype(np.uint16)).save(out, format="PNG")
    return out.getvalue()


def _compressed(ts: Any, fmt: str, data: bytes) -> Any:
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=header(ts, STAMP, "depth_optical"),
        format=fmt,
        data=np.frombuffer(data, dtype=np.uint8).copy(),
    )


@pytest.mark.parametrize("ts", [TS1, TS2], ids=["ros1", "ros2"])
def test_compressed_16uc1_plain_and_compressed_depth(ts: Any) -> None:
    raw = np.nan_to_num(np.round(_depth_m() * 1000.0), nan=0.0).astype(np.uint16)
    expected = np.where(raw == 0, np.nan, raw * 1e-3)
    png = _png_bytes(raw)
    for fmt, data in (
        ("png", png),
        ("16UC1; png", png),
        ("16UC1; compressedDepth png", struct.pack("<iff", 0, 0.0, 0.0) + png),
        ("16UC1; compressedDepth", struct.pack("<iff", 0, 0.0, 0.0) + png),
    ):
        img = decode_compressed_depth(_compressed(ts, fmt, data))
        np.testing.assert_allclose(img.depth, expected, rtol=1e-6, equal_nan=True, err_msg=fmt)


def test_compressed_32fc1_inverse_depth() -> None:
    """compressedDepth's 32FC1 layout: q = A/depth + B, 0 for no return (its codec's defaults:
    depth_max 10 m, quantization 100)."""
    a = 100.0 * 101.0 / 2.0
    b = 1.0 - a / 10.0
    d = _depth_m()
    q = np.where(np.isnan(d), 0, np.round(a / np.nan_to_num(d, nan=1.0) + b)).astype(np.uint16)
    png = struct.pack("<iff", 0, a, b) + _png_bytes(q)
    img = decode_compressed_depth(_compressed(TS2, "32FC1; compressedDepth png", png))
    expected = np.where(q == 0, np.nan, np.float32(a) / (q.astype(np.float32) - np.float32(b)))
    np.testing.assert_allclose(img.depth, expected, rtol=1e-6, equal_nan=True)
    # the quantisation step at 2 m is about 2²/A·… : the decoded depth is within 1 mm of the truth
    ok = ~np.isnan(d)
    assert np.abs(img.depth[ok] - d[ok]).max() < 1e-3


def test_compressed_errors() -> None:
    raw = np.ones((H, W), np.uint16)
    with pytest.raises(LogError, match=r"format 'bgr8; jpeg compressed bgr8' is not depth"):
        decode_compressed_depth(_compressed(TS2, "bgr8; jpeg compressed bgr8", b"\xff\xd8"))
    with pytest.raises(LogError, match=r"holds no PNG \(jpeg cannot carry depth\)"):
        decode_compressed_depth(_compressed(TS2, "16UC1; compressedDepth", b"\xff\xd8" * 20))
    with pytest.raises(LogError, match=r"32FC1 depth needs the compressedDepth header"):
        decode_compressed_depth(_compressed(TS2, "32FC1; png", _png_bytes(raw)))
    rgb = io.BytesIO()
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(rgb, format="PNG")
    with pytest.raises(LogError, match=r"PNG of mode RGB is not 16-bit depth"):
        decode_compressed_depth(_compressed(TS2, "png", rgb.getvalue()))
    with pytest.raises(LogError, match=r"cannot decode the PNG"):
        decode_compressed_depth(_compressed(TS2, "png", _png_bytes(raw)[:40]))


def _camera_info(ts: Any, K: list[float], D: list[float]) -> Any:
    ros1 = "K" in dict(ts.fielddefs["sensor_msgs/msg/CameraInfo"][1])
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    arrays = {
        "d": np.asarray(D, dtype=np.float64),
        "k": np.asarray(K, dtype=np.float64),
        "r": np.eye(3).ravel(),
        "p": np.zeros(12),
    }
    if ros1:
        arrays = {k.upper(): v for k, v in arrays.items()}
    return ts.types["sensor_msgs/msg/CameraInfo"](
        header=header(ts, STAMP, "/depth_optical"),
        height=424,
        width=512,
        distortion_model="plumb_bob",
        binning_x=0,
        binning_y=0,
        roi=roi,
        **arrays,
    )


@pytest.mark.parametrize("ts", [TS1, TS2], ids=["ros1", "ros2"])
def test_camera_info(ts: Any) -> None:
    K = [365.0, 0.0, 256.5, 0.0, 366.0, 212.25, 0.0, 0.0, 1.0]
    info = decode_camera_info(_camera_info(ts, K, [0.09, -0.27, 0.001, -0.002, 0.1]))
    assert (info.width, info.height, info.frame_id) == (512, 424, "depth_optical")
    np.testing.assert_array_equal(info.K, np.reshape(K, (3, 3)))
    assert info.D == (0.09, -0.27, 0.001, -0.002, 0.1)
    assert info.distortion_model == "plumb_bob" and info.distorted
    with pytest.raises(LogError, match=r"K has focal lengths fx 0, fy 366"):
        decode_camera_info(_camera_info(ts, [0.0, *K[1:]], []))
