"""The work of ``lasermap depth2scan``: a log's depth images → the same log plus virtual scans.

Beside the stages (like `lasermap_cli.simulate`): it reads the log and its tf, resolves the
virtual laser pose, runs `lasermap_cli.depth2scan.VirtualScanner` on every depth image and
writes the copy with `lasermap_cli.io.logwriter.copy_log`. The virtual laser is placed

- on a frame of the log's tf (``virtual_frame``), or
- at ``T_base_virtual`` (``virtual_pose``) with a static tf ``base → frame_id`` added, or
- by default at the camera's origin, levelled in the base frame and turned to the camera's
  heading (the scan ``depthimage_to_laserscan`` takes for a level camera), also added to tf.

The chain from the virtual frame to the camera must be static (a camera fixed on the robot).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.depth2scan import VirtualScanner, VirtualScanParams
from lasermap_cli.errors import LogError
from lasermap_cli.geometry.se3 import from_rotation_translation, invert, rpy_deg_to_rotation
from lasermap_cli.io.images import (
    COMPRESSED_IMAGE,
    IMAGE,
    camera_info_topic,
    decode_compressed_depth,
    decode_depth_image,
    read_camera_info,
)
from lasermap_cli.io.logs import LASER_SCAN, TF_MESSAGE, TF_TOPICS, Log, open_log
from lasermap_cli.io.logwriter import Added, copy_log, laser_scan_message, static_tf_message

__all__ = ["Depth2ScanResult", "VirtualPose", "depth_to_scans", "pose_matrix"]

logger = logging.getLogger(__name__)
F64 = NDArray[np.float64]


def pose_matrix(xyz_rpy_deg: Sequence[float]) -> F64:
    """``x, y, z`` (m), ``roll, pitch, yaw`` (deg, extrinsic x-y-z) → a 4×4 transform."""
    if len(xyz_rpy_deg) != 6:
        raise ValueError(f"a pose is x, y, z, roll, pitch, yaw, not {list(xyz_rpy_deg)}")
    x, y, z, roll, pitch, yaw = xyz_rpy_deg
    return from_rotation_translation(rpy_deg_to_rotation((roll, pitch, yaw)), (x, y, z))


@dataclass(frozen=True)
class VirtualPose:
    """Where the virtual laser is: an existing tf ``frame``, or ``T_base_virtual`` (then the
    scans' frame is ``frame`` and a static tf is added); neither: the levelled default."""

    frame: str = "virtual_laser"
    T_base_virtual: F64 | None = None
    existing: bool = False


@dataclass(frozen=True)
class Depth2ScanResult:
    """Figures of one conversion (the command prints them)."""

    out: Path
    scan_topic: str
    frame: str
    frames: int
    returns_per_scan: float
    convert_s: float
    messages: int
    T_base_virtual: F64 | None


def _static(log: Log, target: str, source: str, what: str) -> F64:
    if target == source:
        return np.eye(4)
    tf = log.tf() if any(t in log.topics() for t in TF_TOPICS) else None
    if tf is None or not tf.can_transform(target, source):
        raise LogError(
            f"{log.path.name}: no transform {target} → {source} in the log's tf ({what})"
        )
    if not tf.is_static(target, source):
        raise LogError(
            f"{log.path.name}: the transform {target} → {source} moves; depth2scan needs the "
            "camera fixed to the virtual laser's frame"
        )
    return tf.lookup(target, source)


def _levelled(T_base_camera: F64) -> F64:
    """The camera's origin, levelled in the base frame, turned to its optical axis' heading."""
    z_axis = T_base_camera[:3, 2]
    yaw = math.degrees(math.atan2(z_axis[1], z_axis[0]))
    x, y, z = (float(v) for v in T_base_camera[:3, 3])
    return pose_matrix((x, y, z, 0.0, 0.0, yaw))


def depth_to_scans(
    log_path: Path,
    out: Path,
    *,
    depth_topic: str,
    pose: VirtualPose,
    params: VirtualScanParams,
    scan_topic: str | None = None,
    camera_info: str | None = None,
    base_frame: str = "base_link",
    progress: Callable[[int], None] | None = None,
) -> Depth2ScanResult:
    """Convert ``depth_topic``'s images of the log into LaserScans on ``scan_topic`` (default
    ``/<frame>/depth_scan``) and write the log with them into ``out`` (see the module docstring)."""
    with open_log(log_path) as log:
        info_topic = log.topic(depth_topic, (IMAGE, COMPRESSED_IMAGE))
        if info_topic.count == 0:
            raise LogError(f"{log.path.name}: topic {depth_topic} holds no depth image")
        decode = decode_depth_image if info_topic.msgtype == IMAGE else decode_compressed_depth
        info = read_camera_info(log, camera_info_topic(log, depth_topic, camera_info))
        topic = scan_topic or f"/{pose.frame}/depth_scan"
        if topic in log.topics():
            raise LogError(f"{log.path.name}: topic {topic} exists; pass another --scan-topic")
        T_base_virtual: F64 | None = None
        if pose.existing:
            T_virtual_camera = _static(log, pose.frame, info.frame_id, "--virtual-frame")
        else:
            T_base_camera = _static(log, base_frame, info.frame_id, "camera mount")
            T_base_virtual = (
                pose.T_base_virtual if pose.T_base_virtual is not None else _levelled(T_base_camera)
            )
            if pose.frame in log.tf().frames:
                raise LogError(
                    f"{log.path.name}: frame {pose.frame!r} is in the log's tf already; use "
                    "--virtual-frame for it or --frame-id for a new one"
                )
            T_virtual_camera = invert(T_base_virtual) @ T_base_camera
        scanner = VirtualScanner(info, T_virtual_camera, params)
        counts: list[int] = []
        spent = [0.0]

        def scans(_topic: str, t_ns: int, msg: Any) -> list[Added]:
            image = decode(msg)
            start = time.perf_counter()
            scan = scanner.scan(image, pose.frame)
            spent[0] += time.perf_counter() - start
            counts.append(int(np.isfinite(scan.ranges).sum()))
            return [Added(topic, LASER_SCAN, t_ns, lambda store: laser_scan_message(store, scan))]

        first: list[Added] = []
        if T_base_virtual is not None:
            start_ns = round(log.start * 1e9)
            T = T_base_virtual
            first.append(
                Added(
                    "/tf_static",
                    TF_MESSAGE,
                    start_ns,
                    lambda store: static_tf_message(
                        store, log.start, [(base_frame, pose.frame, T)]
                    ),
                )
            )
        written = copy_log(log, out, scans, watch=[depth_topic], first=first, progress=progress)
    return Depth2ScanResult(
        out=out,
        scan_topic=topic,
        frame=pose.frame,
        frames=len(counts),
        returns_per_scan=float(np.mean(counts)),
        convert_s=spent[0],
        messages=written,
        T_base_virtual=T_base_virtual,
    )
