"""Colour-image decoders (io/images.py) on messages built in memory with both typestores."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from PIL import Image

from lasermap_cli.errors import LogError
from lasermap_cli.io.images import decode_colour_image, decode_compressed_colour
from tests.io.logs_factory import TS1, TS2, header

STAMP = 1_700_000_002.25
H, W = 4, 5
STORES = [pytest.param(TS1, id="ros1"), pytest.param(TS2, id="ros2")]


def _rgb() -> np.ndarray:
    return (np.arange(H * W * 3, dtype=np.uint16).reshape(H, W, 3) * 4 % 256).astype(np.uint8)


def _image(ts: Any, pixels: np.ndarray, encoding: str, pad: int = 0) -> Any:
    h, w = pixels.shape[:2]
    row = pixels[0].nbytes
    raw = pixels.tobytes()
    data = b"".join(raw[i * row : (i + 1) * row] + b"\xee" * pad for i in range(h))
    return ts.types["sensor_msgs/msg/Image"](
        header=header(ts, STAMP, "/rgb_optical"),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=row + pad,
        data=np.frombuffer(data, dtype=np.uint8),
    )


def _compressed(ts: Any, data: bytes, fmt: str) -> Any:
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=header(ts, STAMP, "rgb_optical"), format=fmt, data=np.frombuffer(data, np.uint8)
    )


def _encoded(pixels: np.ndarray, fmt: str, mode: str = "RGB") -> bytes:
    out = io.BytesIO()
    Image.fromarray(pixels, mode).save(
        out, format=fmt, **({"quality": 98} if fmt == "JPEG" else {})
    )
    return out.getvalue()


@pytest.mark.parametrize("ts", STORES)
@pytest.mark.parametrize("pad", [0, 3])
def test_raw_encodings_become_rgb(ts: Any, pad: int) -> None:
    rgb = _rgb()
    for encoding, pixels in [
        ("rgb8", rgb),
        ("bgr8", rgb[:, :, ::-1]),
        ("rgba8", np.dstack([rgb, np.full((H, W), 7, np.uint8)])),
        ("BGRA8", np.dstack([rgb[:, :, ::-1], np.full((H, W), 7, np.uint8)])),
    ]:
        image = decode_colour_image(_image(ts, np.ascontiguousarray(pixels), encoding, pad))
        assert image.stamp == pytest.approx(STAMP)
        assert image.frame_id == "rgb_optical"
        np.testing.assert_array_equal(image.rgb, rgb, err_msg=encoding)
    grey = rgb[:, :, 1]
    image = decode_colour_image(_image(ts, np.ascontiguousarray(grey), "mono8", pad))
    np.testing.assert_array_equal(image.rgb, np.dstack([grey, grey, grey]))


@pytest.mark.parametrize("ts", STORES)
def test_png_and_jpeg_become_rgb(ts: Any) -> None:
    rgb = np.zeros((16, 16, 3), np.uint8)
    rgb[:, :8] = (200, 40, 40)
    rgb[:, 8:] = (30, 60, 220)
    png = decode_compressed_colour(_compressed(ts, _encoded(rgb, "PNG"), "rgb8; png compressed"))
    np.testing.assert_array_equal(png.rgb, rgb)
    jpeg = decode_compressed_colour(_compressed(ts, _encoded(rgb, "JPEG"), "jpeg"))
    assert jpeg.shape == (16, 16)
    inner = np.r_[0:6, 10:16]  # away from the edge between the halves (JPEG blocks ring there)
    assert np.abs(jpeg.rgb[:, inner].astype(int) - rgb[:, inner]).max() <= 8
    grey = decode_compressed_colour(_compressed(ts, _encoded(rgb[:, :, 0], "PNG", "L"), "png"))
    np.testing.assert_array_equal(grey.rgb[:, :, 2], rgb[:, :, 0])


def test_bad_colour_images_are_one_line_errors() -> None:
    ts = TS2
    with pytest.raises(LogError, match=r"encoding '32FC1' is not a colour image \(lasermap reads"):
        decode_colour_image(_image(ts, np.zeros((H, W, 4), np.uint8), "32FC1"))
    short = _image(ts, _rgb(), "rgb8")
    short.data = short.data[:-5]
    with pytest.raises(LogError, match="55 bytes with step 15 cannot hold 4 rows of 15 bytes"):
        decode_colour_image(short)
    with pytest.raises(LogError, match="holds neither a JPEG nor a PNG"):
        decode_compressed_colour(_compressed(ts, b"GIF89a....", "gif"))
    broken = _encoded(np.zeros((16, 16, 3), np.uint8), "JPEG")[:40]
    with pytest.raises(LogError, match="cannot decode the image"):
        decode_compressed_colour(_compressed(ts, broken, "jpeg"))
    depth = io.BytesIO()
    Image.fromarray(np.full((4, 4), 1000, np.uint16)).save(depth, format="PNG")
    with pytest.raises(LogError, match="is depth, not colour"):
        decode_compressed_colour(_compressed(ts, depth.getvalue(), "16UC1; png"))
