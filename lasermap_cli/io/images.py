"""Depth cameras: ``sensor_msgs/Image``, ``sensor_msgs/CompressedImage`` (PNG depth) and
``sensor_msgs/CameraInfo`` → `DepthImage` and `CameraInfo` records.

Depth is returned as float32 metres with NaN where the camera measured nothing, whatever the
encoding: ``16UC1``/``mono16`` are millimetres (0 = no return), ``32FC1`` metres (0 or NaN =
no return). Raw images honour ``is_bigendian`` and a ``step`` that pads the rows. Compressed
images are PNG, either plain (16-bit millimetres) or ROS ``compressedDepth``: a 12-byte header
(int32 format, float32 depthQuantA, depthQuantB) before the PNG, where a ``32FC1`` image holds
quantised inverse depth ``q = A / depth + B`` (``depth = A / (q − B)``, q = 0: no return) and a
``16UC1`` image millimetres. PNG decoding uses Pillow. Anything else is a one-line `LogError`.

Colour cameras: raw ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` and ``mono8`` images and JPEG or
PNG ``CompressedImage``s become a `ColourImage` of (H, W, 3) uint8 RGB (grey repeated for
mono8), so that colouring a cloud never depends on how the camera was recorded.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.errors import LogError
from lasermap_cli.io.messages import frame_name, stamp_seconds

if TYPE_CHECKING:
    from lasermap_cli.io.logs import Log

__all__ = [
    "CAMERA_INFO",
    "COLOUR_ENCODINGS",
    "COMPRESSED_IMAGE",
    "DEPTH_ENCODINGS",
    "IMAGE",
    "CameraInfo",
    "ColourImage",
    "DepthImage",
    "camera_info_topic",
    "colour_images",
    "decode_camera_info",
    "decode_colour",
    "decode_colour_image",
    "decode_compressed_colour",
    "decode_compressed_depth",
    "decode_depth",
    "decode_depth_image",
    "depth_images",
    "image_topic_size",
    "read_camera_info",
]

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
#: raw encodings read as depth → (NumPy kind, metres per unit)
DEPTH_ENCODINGS: dict[str, tuple[str, float]] = {
    "16uc1": ("u2", 1e-3),
    "mono16": ("u2", 1e-3),
    "32fc1": ("f4", 1.0),
}
#: raw colour encodings → (channels, RGB channel order within a pixel)
COLOUR_ENCODINGS: dict[str, tuple[int, tuple[int, ...]]] = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
    "mono8": (1, (0, 0, 0)),
}
_JPEG_MAGIC = b"\xff\xd8\xff"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_DEPTH_HEADER = struct.Struct("<iff")  # compressed_depth_image_transport ConfigHeader


@dataclass(frozen=True)
class DepthImage:
    """One depth image: ``depth`` (H, W) float32 metres along the optical axis (z), NaN where
    there is no return; ``stamp`` the header stamp (s); ``frame_id`` the optical frame."""

    stamp: float
    frame_id: str
    depth: NDArray[np.float32]

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.depth.shape
        return int(h), int(w)


@dataclass(frozen=True)
class CameraInfo:
    """A camera's calibration (``sensor_msgs/CameraInfo``): ``K`` 3×3 intrinsics (pixels),
    distortion coefficients ``D`` of ``distortion_model`` (``plumb_bob``: k1 k2 p1 p2 k3;
    ``rational_polynomial``: k1 k2 p1 p2 k3 k4 k5 k6), image size in pixels, optical frame."""

    stamp: float
    frame_id: str
    width: int
    height: int
    K: NDArray[np.float64]
    D: tuple[float, ...]
    distortion_model: str

    @property
    def distorted(self) -> bool:
        return any(d != 0.0 for d in self.D)


@dataclass(frozen=True)
class ColourImage:
    """One colour image: ``rgb`` (H, W, 3) uint8; ``stamp`` the header stamp (s);
    ``frame_id`` the optical frame."""

    stamp: float
    frame_id: str
    rgb: NDArray[np.uint8]

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.rgb.shape[:2]
        return int(h), int(w)


def _field(msg: Any, lower: str) -> Any:
    """A CameraInfo array by its ROS 2 (``k``) or ROS 1 (``K``) name."""
    value = getattr(msg, lower, None)
    return getattr(msg, lower.upper()) if value is None else value


def decode_camera_info(msg: Any) -> CameraInfo:
    """``sensor_msgs/CameraInfo`` → `CameraInfo`; `LogError` when K has no positive, finite
    focal lengths (no pixel would have a ray)."""
    K = np.asarray(_field(msg, "k"), dtype=np.float64).reshape(3, 3)
    frame = frame_name(msg.header.frame_id)
    fx, fy = float(K[0, 0]), float(K[1, 1])
    if not (np.isfinite(K).all() and fx > 0 and fy > 0):
        raise LogError(
            f"CameraInfo in frame {frame!r}: K has focal lengths fx {fx:g}, fy {fy:g}; "
            "a calibrated camera has positive ones"
        )
    return CameraInfo(
        stamp=stamp_seconds(msg.header.stamp),
        frame_id=frame,
        width=int(msg.width),
        height=int(msg.height),
        K=K,
        D=tuple(float(d) for d in _field(msg, "d")),
        distortion_model=str(msg.distortion_model),
    )


def _rows(data: NDArray[np.uint8], height: int, row: int, step: int, what: str) -> NDArray[Any]:
    """(height, row) bytes of an image whose rows start every ``step`` bytes."""
    need = step * (height - 1) + row if height else 0
    if step < row or data.size < need:
        raise LogError(
            f"{what}: {data.size} bytes with step {step} cannot hold {height} rows of {row} bytes"
        )
    if height == 0 or row == 0:
        return np.zeros((height, row), np.uint8)
    if data.size >= step * height:
        return data[: step * height].reshape(height, step)[:, :row]
    data = np.ascontiguousarray(data)
    return np.lib.stride_tricks.as_strided(data, shape=(height, row), strides=(step, 1))


def decode_depth(
    data: NDArray[np.uint8],
    *,
    width: int,
    height: int,
    encoding: str,
    step: int | None = None,
    bigendian: bool = False,
    what: str = "Image",
) -> NDArray[np.float32]:
    """Raw depth bytes → (height, width) float32 metres, NaN where there is no return."""
    known = DEPTH_ENCODINGS.get(encoding.strip().lower())
    if known is None:
        raise LogError(
            f"{what}: encoding {encoding!r} is not depth (lasermap reads 16UC1/mono16 in mm "
            "and 32FC1 in m)"
        )
    kind, scale = known
    item = np.dtype(kind).itemsize
    row = width * item
    rows = _rows(np.asarray(data, dtype=np.uint8).reshape(-1), height, row, step or row, what)
    raw = np.ascontiguousarray(rows).view((">" if bigendian else "<") + kind).reshape(height, width)
    if kind == "u2":
        depth = raw.astype(np.float32)
        depth *= np.float32(scale)
        depth[raw == 0] = np.nan
        return depth
    depth = raw.astype(np.float32)  # native byte order, a copy
    depth[~(depth > 0)] = np.nan  # 0, negative, NaN: no return
    depth[np.isinf(depth)] = np.nan
    return depth


def decode_depth_image(msg: Any) -> DepthImage:
    """``sensor_msgs/Image`` (16UC1/mono16 mm, 32FC1 m) → `DepthImage`."""
    stamp = stamp_seconds(msg.header.stamp)
    frame = frame_name(msg.header.frame_id)
    depth = decode_depth(
        np.asarray(msg.data, dtype=np.uint8),
        width=int(msg.width),
        height=int(msg.height),
        encoding=str(msg.encoding),
        step=int(msg.step),
        bigendian=bool(msg.is_bigendian),
        what=f"Image in frame {frame!r} at {stamp:.3f} s",
    )
    return DepthImage(stamp, frame, depth)


def _png(data: bytes, what: str) -> NDArray[np.uint16]:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as img:
            if img.format != "PNG":
                raise LogError(f"{what}: not a PNG image ({img.format})")
            if img.mode not in ("I;16", "I;16B", "I"):
                raise LogError(f"{what}: PNG of mode {img.mode} is not 16-bit depth")
            out = np.asarray(img, dtype=np.uint16)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as err:
        raise LogError(f"{what}: cannot decode the PNG ({err})") from err
    return out


def decode_compressed_depth(msg: Any) -> DepthImage:
    """``sensor_msgs/CompressedImage`` with PNG depth (plain or ``compressedDepth``) →
    `DepthImage` (see the module docstring for the two layouts)."""
    stamp = stamp_seconds(msg.header.stamp)
    frame = frame_name(msg.header.frame_id)
    what = f"CompressedImage in frame {frame!r} at {stamp:.3f} s"
    fmt = str(msg.format).strip()
    data = bytes(np.asarray(msg.data, dtype=np.uint8))
    encoding = fmt.split(";")[0].strip().lower() if ";" in fmt else "16uc1"
    if encoding not in DEPTH_ENCODINGS:
        raise LogError(f"{what}: format {fmt!r} is not depth (16UC1 or 32FC1 PNG)")
    if data.startswith(_PNG_MAGIC):
        quant = None
    elif data[_DEPTH_HEADER.size :].startswith(_PNG_MAGIC):
        _, a, b = _DEPTH_HEADER.unpack_from(data)
        quant = (a, b)
        data = data[_DEPTH_HEADER.size :]
    else:
        raise LogError(f"{what}: format {fmt!r} holds no PNG (jpeg cannot carry depth)")
    raw = _png(data, what)
    if encoding == "32fc1":
        if quant is None:
            raise LogError(f"{what}: 32FC1 depth needs the compressedDepth header")
        a, b = quant
        q = raw.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.float32(a) / (q - np.float32(b))
        depth[(raw == 0) | ~(depth > 0)] = np.nan
        return DepthImage(stamp, frame, depth.astype(np.float32))
    depth = raw.astype(np.float32) * np.float32(1e-3)
    depth[raw == 0] = np.nan
    return DepthImage(stamp, frame, depth)


def decode_colour(
    data: NDArray[np.uint8],
    *,
    width: int,
    height: int,
    encoding: str,
    step: int | None = None,
    what: str = "Image",
) -> NDArray[np.uint8]:
    """Raw colour bytes (`COLOUR_ENCODINGS`) → (height, width, 3) uint8 RGB."""
    known = COLOUR_ENCODINGS.get(encoding.strip().lower())
    if known is None:
        raise LogError(
            f"{what}: encoding {encoding!r} is not a colour image (lasermap reads "
            f"{', '.join(COLOUR_ENCODINGS)}, or JPEG/PNG CompressedImage)"
        )
    channels, order = known
    row = width * channels
    rows = _rows(np.asarray(data, dtype=np.uint8).reshape(-1), height, row, step or row, what)
    pixels = np.ascontiguousarray(rows).reshape(height, width, channels)
    return np.ascontiguousarray(pixels[:, :, list(order)])


def decode_colour_image(msg: Any) -> ColourImage:
    """``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8) → `ColourImage`."""
    stamp = stamp_seconds(msg.header.stamp)
    frame = frame_name(msg.header.frame_id)
    rgb = decode_colour(
        np.asarray(msg.data, dtype=np.uint8),
        width=int(msg.width),
        height=int(msg.height),
        encoding=str(msg.encoding),
        step=int(msg.step),
        what=f"Image in frame {frame!r} at {stamp:.3f} s",
    )
    return ColourImage(stamp, frame, rgb)


def decode_compressed_colour(msg: Any) -> ColourImage:
    """``sensor_msgs/CompressedImage`` holding a JPEG or PNG → `ColourImage` (Pillow decodes
    to RGB whatever the ``format`` string says: image_transport writes true colours)."""
    from PIL import Image, UnidentifiedImageError

    stamp = stamp_seconds(msg.header.stamp)
    frame = frame_name(msg.header.frame_id)
    what = f"CompressedImage in frame {frame!r} at {stamp:.3f} s"
    data = bytes(np.asarray(msg.data, dtype=np.uint8))
    if not (data.startswith(_JPEG_MAGIC) or data.startswith(_PNG_MAGIC)):
        raise LogError(f"{what}: format {str(msg.format)!r} holds neither a JPEG nor a PNG")
    try:
        with Image.open(io.BytesIO(data)) as img:
            if img.mode in ("I;16", "I;16B", "I", "F"):
                raise LogError(f"{what}: a {img.mode} image is depth, not colour")
            rgb = np.asarray(img.convert("RGB"), dtype=np.uint8)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as err:
        raise LogError(f"{what}: cannot decode the image ({' '.join(str(err).split())})") from err
    return ColourImage(stamp, frame, np.ascontiguousarray(rgb))


# ------------------------------------------------------------------------------ from a log


def colour_images(log: Log, topic: str) -> Iterator[ColourImage]:
    """The colour images of ``topic`` (Image or CompressedImage) as `ColourImage`s."""
    info = log.topic(topic, (IMAGE, COMPRESSED_IMAGE))
    decode = decode_colour_image if info.msgtype == IMAGE else decode_compressed_colour
    for _, _, msg in log.messages(topic):
        yield decode(msg)


def depth_images(log: Log, topic: str) -> Iterator[DepthImage]:
    """The depth images of ``topic`` (Image or CompressedImage) as `DepthImage`s."""
    info = log.topic(topic, (IMAGE, COMPRESSED_IMAGE))
    decode = decode_depth_image if info.msgtype == IMAGE else decode_compressed_depth
    for _, _, msg in log.messages(topic):
        yield decode(msg)


def camera_info_topic(log: Log, depth_topic: str, wanted: str | None = None) -> str:
    """The CameraInfo topic of ``depth_topic``: ``wanted``; else ``camera_info`` beside it
    (``/cam/depth/image_raw`` → ``/cam/depth/camera_info``, also one level up); else the log's
    only CameraInfo topic. `LogError` naming the candidates when there is none."""
    if wanted is not None:
        log.topic(wanted, CAMERA_INFO)
        return wanted
    infos = log.topics_of_type(CAMERA_INFO)
    parts = depth_topic.rstrip("/").split("/")
    for up in (1, 2):
        sibling = "/".join([*parts[:-up], "camera_info"]) if len(parts) > up else ""
        if sibling in infos:
            return sibling
    if len(infos) == 1:
        return infos[0]
    listed = ", ".join(infos) or "none"
    raise LogError(
        f"{log.path.name}: no sensor_msgs/CameraInfo for {depth_topic} "
        f"(CameraInfo topics: {listed}); pass --camera-info-topic"
    )


def read_camera_info(log: Log, topic: str) -> CameraInfo:
    """The first CameraInfo of ``topic`` (a camera's calibration does not change in a log)."""
    log.topic(topic, CAMERA_INFO)
    for _, _, msg in log.messages(topic):
        return decode_camera_info(msg)
    raise LogError(f"{log.path.name}: topic {topic} holds no CameraInfo message")


def image_topic_size(log: Log, topic: str) -> tuple[int, int, str] | None:
    """(width, height, encoding or format) of the first message of an Image, CompressedImage
    or CameraInfo ``topic`` (a compressed image is decoded for its size); None when empty."""
    info = log.topic(topic, (IMAGE, COMPRESSED_IMAGE, CAMERA_INFO))
    for _, _, msg in log.messages(topic):
        if info.msgtype == COMPRESSED_IMAGE:
            from PIL import Image, UnidentifiedImageError

            data = bytes(np.asarray(msg.data, dtype=np.uint8))
            start = data.find(_PNG_MAGIC, 0, _DEPTH_HEADER.size + 1)
            try:
                with Image.open(io.BytesIO(data[max(start, 0) :])) as img:
                    return int(img.width), int(img.height), str(msg.format)
            except (UnidentifiedImageError, OSError) as err:
                raise LogError(f"{log.path.name}: {topic}: cannot read the image ({err})") from err
        kind = str(msg.encoding) if info.msgtype == IMAGE else str(msg.distortion_model)
        return int(msg.width), int(msg.height), kind
    return None
