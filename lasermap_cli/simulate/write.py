"""Writing a `SimulatedSurvey`: the log (ROS1 bag, ROS2 bag directory, or MCAP) and the
ground-truth files beside it.

Messages are built and serialised with the rosbags typestores (ROS1 Noetic for .bag,
ROS2 Humble CDR for ROS2 bags and MCAP); the bag files themselves are written by the
rosbags writers and the ``mcap`` library. Everything goes through `io.atomic`.
"""

from __future__ import annotations

import heapq
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lasermap_cli.errors import ExportError
from lasermap_cli.io.atomic import atomic_dir, atomic_path, atomic_write_text
from lasermap_cli.io.grids import OccupancyGrid, write_map_server
from lasermap_cli.io.records import JointStateSample, LaserScan, OdometrySample, PointSlice
from lasermap_cli.io.rig import Rig, write_rig
from lasermap_cli.io.trajectories import write_tum
from lasermap_cli.simulate.camera import (
    CAMERA_FRAME,
    OPTICAL_FRAME,
    RGB_CAMERA_FRAME,
    RGB_OPTICAL_FRAME,
    T_LINK_OPTICAL,
    DepthFrame,
    RgbFrame,
    T_base_link,
    T_base_rgb_link,
    camera_info,
    rgb_camera_info,
)
from lasermap_cli.simulate.survey import JOINT_TOPIC, ODOMETRY_TOPIC, SimulatedSurvey

__all__ = [
    "COMPRESSIONS",
    "LOG_FORMATS",
    "NAVIGATION_BAND",
    "check_log_options",
    "log_path",
    "message_count",
    "navigation_truth",
    "write_ground_truth",
    "write_ply_mesh",
    "write_survey",
]

# (step, robot) heights over the floor of gt_navigation, m: export-map's defaults
NAVIGATION_BAND = (0.1, 1.0)

LOG_FORMATS = ("bag", "ros2", "mcap")
COMPRESSIONS = ("none", "lz4", "bz2", "zstd")
_TF_MSGDEF_ROS1 = "geometry_msgs/TransformStamped[] transforms\n"

Progress = Callable[[int], None] | None


def log_path(out_dir: str | os.PathLike[str], fmt: str) -> Path:
    """Where `write_survey` puts the log: survey.bag, survey (ROS2 directory), survey.mcap."""
    name = {"bag": "survey.bag", "ros2": "survey", "mcap": "survey.mcap"}
    if fmt not in name:
        raise ExportError(f"unknown log format '{fmt}' (known: {', '.join(LOG_FORMATS)})")
    return Path(out_dir) / name[fmt]


# -- messages --------------------------------------------------------------------------


class _Messages:
    """Builds typestore message objects for one ROS version."""

    def __init__(self, ros: int) -> None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.ros = ros
        self.store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.store.types:
            self.store.register(get_types_from_msg(_TF_MSGDEF_ROS1, "tf2_msgs/msg/TFMessage"))
        t = self.store.types
        self.Header = t["std_msgs/msg/Header"]
        self.Time = t["builtin_interfaces/msg/Time"]
        self.LaserScan = t["sensor_msgs/msg/LaserScan"]
        self.PointCloud2 = t["sensor_msgs/msg/PointCloud2"]
        self.PointField = t["sensor_msgs/msg/PointField"]
        self.JointState = t["sensor_msgs/msg/JointState"]
        self.TFMessage = t["tf2_msgs/msg/TFMessage"]
        self.TransformStamped = t["geometry_msgs/msg/TransformStamped"]
        self.Transform = t["geometry_msgs/msg/Transform"]
        self.Vector3 = t["geometry_msgs/msg/Vector3"]
        self.Quaternion = t["geometry_msgs/msg/Quaternion"]
        self.Odometry = t["nav_msgs/msg/Odometry"]
        self.Pose = t["geometry_msgs/msg/Pose"]
        self.Point = t["geometry_msgs/msg/Point"]
        self.PoseWithCovariance = t["geometry_msgs/msg/PoseWithCovariance"]
        self.Twist = t["geometry_msgs/msg/Twist"]
        self.TwistWithCovariance = t["geometry_msgs/msg/TwistWithCovariance"]
        self.Image = t["sensor_msgs/msg/Image"]
        self.CompressedImage = t["sensor_msgs/msg/CompressedImage"]
        self.CameraInfo = t["sensor_msgs/msg/CameraInfo"]
        self.RegionOfInterest = t["sensor_msgs/msg/RegionOfInterest"]
        self._seq = 0
        fields = [("x", 0), ("y", 4), ("z", 8), ("intensity", 12), ("time", 16)]
        self.cloud_fields = [
            self.PointField(name=n, offset=o, datatype=7, count=1) for n, o in fields
        ]

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        if self.ros == 1:
            return bytes(self.store.serialize_ros1(msg, msgtype))
        return bytes(self.store.serialize_cdr(msg, msgtype))

    def header(self, stamp: float, frame: str) -> Any:
        sec = math.floor(stamp)
        nsec = round((stamp - sec) * 1e9)
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        time = self.Time(sec=int(sec), nanosec=int(nsec))
        if self.ros == 1:
            self._seq += 1
            return self.Header(seq=self._seq, stamp=time, frame_id=frame)
        return self.Header(stamp=time, frame_id=frame)

    @staticmethod
    def stamp_of(header: Any) -> float:
        return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)

    def laser_scan(self, scan: LaserScan) -> Any:
        return self.LaserScan(
            header=self.header(scan.stamp, scan.frame_id), **scan.message_fields()
        )

    def point_cloud(self, cloud: PointSlice) -> Any:
        header = self.header(cloud.stamp, cloud.frame_id)
        n = len(cloud)
        table = np.empty((n, 5), dtype="<f4")
        table[:, :3] = cloud.xyz
        table[:, 3] = cloud.intensity
        table[:, 4] = cloud.time - self.stamp_of(header)
        return self.PointCloud2(
            header=header,
            height=1,
            width=n,
            fields=self.cloud_fields,
            is_bigendian=False,
            point_step=20,
            row_step=20 * n,
            data=table.reshape(-1).view(np.uint8),
            is_dense=True,
        )

    def joint_state(self, sample: JointStateSample) -> Any:
        return self.JointState(
            header=self.header(sample.stamp, ""),
            name=list(sample.names),
            position=np.asarray(sample.positions, dtype=np.float64),
            velocity=np.asarray(sample.velocities, dtype=np.float64),
            effort=np.zeros(0, dtype=np.float64),
        )

    def transform(self, stamp: float, parent: str, child: str, T: NDArray[np.float64]) -> Any:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        return self.TransformStamped(
            header=self.header(stamp, parent),
            child_frame_id=child,
            transform=self.Transform(
                translation=self.Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                rotation=self.Quaternion(
                    x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                ),
            ),
        )

    def odometry(self, sample: OdometrySample) -> Any:
        p, q = sample.translation, sample.rotation_xyzw
        zero = self.Vector3(x=0.0, y=0.0, z=0.0)
        return self.Odometry(
            header=self.header(sample.stamp, sample.frame_id),
            child_frame_id=sample.child_frame,
            pose=self.PoseWithCovariance(
                pose=self.Pose(
                    position=self.Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                    orientation=self.Quaternion(
                        x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                    ),
                ),
                covariance=np.asarray(sample.covariance, np.float64).reshape(36),
            ),
            twist=self.TwistWithCovariance(
                twist=self.Twist(linear=zero, angular=zero), covariance=np.zeros(36)
            ),
        )

    def tf(self, transforms: list[Any]) -> Any:
        return self.TFMessage(transforms=transforms)

    def depth_image(self, frame: DepthFrame, encoding: str) -> Any:
        """32FC1 metres with NaN for no depth, or 16UC1 millimetres with 0 for none."""
        h, w = frame.depth.shape
        if encoding == "16UC1":
            mm = np.nan_to_num(np.round(frame.depth * 1000.0), nan=0.0)
            raw = np.clip(mm, 0, 65535).astype("<u2")
        else:
            raw = frame.depth.astype("<f4")
        return self.Image(
            header=self.header(frame.stamp, OPTICAL_FRAME),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=w * raw.itemsize,
            data=np.frombuffer(raw.tobytes(), dtype=np.uint8),
        )

    def rgb_image(self, frame: RgbFrame, encoding: str) -> Any:
        """A raw rgb8/bgr8/mono8 ``Image`` or a JPEG/PNG ``CompressedImage`` of ``frame``."""
        h, w, _ = frame.rgb.shape
        header = self.header(frame.stamp, RGB_OPTICAL_FRAME)
        if encoding in ("jpeg", "png"):
            import io

            from PIL import Image

            buffer = io.BytesIO()
            Image.fromarray(frame.rgb, "RGB").save(
                buffer, format=encoding.upper(), **({"quality": 95} if encoding == "jpeg" else {})
            )
            data = np.frombuffer(buffer.getvalue(), dtype=np.uint8)
            return self.CompressedImage(
                header=header, format=f"rgb8; {encoding} compressed bgr8", data=data
            )
        if encoding == "mono8":
            grey = frame.rgb.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
            raw = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
        else:
            raw = frame.rgb[:, :, ::-1] if encoding == "bgr8" else frame.rgb
        raw = np.ascontiguousarray(raw)
        return self.Image(
            header=header,
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=raw.nbytes // h,
            data=np.frombuffer(raw.tobytes(), dtype=np.uint8),
        )

    def camera_info(self, stamp: float, info: Any) -> Any:
        """A ``sensor_msgs/CameraInfo`` (ROS 1 names its arrays in capitals)."""
        P = np.zeros((3, 4))
        P[:, :3] = info.K
        arrays = {
            "d": np.asarray(info.D, dtype=np.float64),
            "k": np.asarray(info.K, dtype=np.float64).ravel(),
            "r": np.eye(3).ravel(),
            "p": P.ravel(),
        }
        if self.ros == 1:
            arrays = {key.upper(): value for key, value in arrays.items()}
        roi = self.RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return self.CameraInfo(
            header=self.header(stamp, info.frame_id),
            height=info.height,
            width=info.width,
            distortion_model=info.distortion_model,
            binning_x=0,
            binning_y=0,
            roi=roi,
            **arrays,
        )


# -- the message stream ----------------------------------------------------------------

_TOPIC_TYPES: dict[str, tuple[str, str]] = {
    "tf_static": ("/tf_static", "tf2_msgs/msg/TFMessage"),
    "tf": ("/tf", "tf2_msgs/msg/TFMessage"),
    "joints": (JOINT_TOPIC, "sensor_msgs/msg/JointState"),
    "odometry": (ODOMETRY_TOPIC, "nav_msgs/msg/Odometry"),
}


def _topics(survey: SimulatedSurvey) -> dict[str, tuple[str, str]]:
    rig = survey.gt_rig
    topics: dict[str, tuple[str, str]] = {"tf_static": _TOPIC_TYPES["tf_static"]}
    topics["profiler"] = (str(rig.sensor("profiler").topic), "sensor_msgs/msg/LaserScan")
    if survey.scanner_slices:
        topics["scanner"] = (str(rig.sensor("scanner").topic), "sensor_msgs/msg/PointCloud2")
    if survey.actuated_scans:
        topics["actuated"] = (str(rig.sensor("actuated").topic), "sensor_msgs/msg/LaserScan")
        angle_on = survey.config.actuated_angle_on
        if angle_on in ("both", "joint"):
            topics["joints"] = _TOPIC_TYPES["joints"]
        if angle_on in ("both", "tf"):
            topics["tf"] = _TOPIC_TYPES["tf"]
    if survey.odometry:
        topics["odometry"] = _TOPIC_TYPES["odometry"]
    camera = survey.config.depth_camera
    if camera is not None and survey.depth_frames:
        topics["depth"] = (camera.topic, "sensor_msgs/msg/Image")
        topics["camera_info"] = (camera.info_topic, "sensor_msgs/msg/CameraInfo")
    rgb = survey.config.rgb_camera
    if rgb is not None and survey.rgb_frames:
        kind = "CompressedImage" if rgb.encoding in ("jpeg", "png") else "Image"
        topics["rgb"] = (rgb.topic, f"sensor_msgs/msg/{kind}")
        topics["rgb_info"] = (rgb.info_topic, "sensor_msgs/msg/CameraInfo")
    return topics


def _static_transforms(
    rig: Rig, messages: _Messages, stamp: float, camera: Any = None, rgb: Any = None
) -> Any:
    """Every sensor's mount, an actuated laser's link on the part its motor turns, and the
    cameras' mounts and optical frames (true, as the profiler's) when it has them."""
    transforms = [
        messages.transform(stamp, rig.base_frame, m.frame, m.T_base_sensor)
        for m in rig.sensors.values()
    ]
    for m in rig.sensors.values():
        a = m.actuation
        if a is not None and a.moving_frame is not None and a.laser_frame is not None:
            transforms.append(
                messages.transform(stamp, a.moving_frame, a.laser_frame, a.T_moving_laser)
            )
    if camera is not None:
        transforms.append(
            messages.transform(stamp, rig.base_frame, CAMERA_FRAME, T_base_link(camera))
        )
        transforms.append(messages.transform(stamp, CAMERA_FRAME, OPTICAL_FRAME, T_LINK_OPTICAL))
    if rgb is not None:
        transforms.append(
            messages.transform(stamp, rig.base_frame, RGB_CAMERA_FRAME, T_base_rgb_link(rgb))
        )
        transforms.append(
            messages.transform(stamp, RGB_CAMERA_FRAME, RGB_OPTICAL_FRAME, T_LINK_OPTICAL)
        )
    return messages.tf(transforms)


def _stream(survey: SimulatedSurvey, messages: _Messages) -> Iterator[tuple[float, str, Any]]:
    """(stamp, key, message) in time order; the guess extrinsics first on /tf_static."""
    t0 = survey.gt_trajectory.start
    camera = survey.config.depth_camera if survey.depth_frames else None
    rgb = survey.config.rgb_camera if survey.rgb_frames else None
    yield t0, "tf_static", _static_transforms(survey.guess_rig, messages, t0, camera, rgb)

    def gen_scans(key: str, scans: list[LaserScan]) -> Iterator[tuple[float, str, Any]]:
        for s in scans:
            yield s.stamp, key, s

    def gen_slices() -> Iterator[tuple[float, str, Any]]:
        for s in survey.scanner_slices:
            yield s.stamp, "scanner", s

    angle_on = survey.config.actuated_angle_on

    def gen_joints() -> Iterator[tuple[float, str, Any]]:
        for j in survey.joint_states:
            if angle_on in ("both", "joint"):
                yield j.stamp, "joints", j
            if angle_on in ("both", "tf"):
                yield j.stamp, "tf", j

    def gen_odometry() -> Iterator[tuple[float, str, Any]]:
        for o in survey.odometry:
            yield o.stamp, "odometry", o

    def gen_depth() -> Iterator[tuple[float, str, Any]]:
        for f in survey.depth_frames:
            yield f.stamp, "camera_info", f
            yield f.stamp, "depth", f

    def gen_rgb() -> Iterator[tuple[float, str, Any]]:
        for f in survey.rgb_frames:
            yield f.stamp, "rgb_info", f
            yield f.stamp, "rgb", f

    parts = [gen_scans("profiler", survey.profiler_scans), gen_slices(), gen_odometry()]
    if camera is not None:
        parts.append(gen_depth())
        info = camera_info(camera)
    if rgb is not None:
        parts.append(gen_rgb())
        info_rgb = rgb_camera_info(rgb)
    if survey.actuated_scans:
        parts += [gen_scans("actuated", survey.actuated_scans), gen_joints()]
    actuated = survey.gt_rig.sensors.get("actuated")
    for stamp, key, record in heapq.merge(*parts, key=lambda item: item[0]):
        if key in ("profiler", "actuated"):
            yield stamp, key, messages.laser_scan(record)
        elif key == "scanner":
            yield stamp, key, messages.point_cloud(record)
        elif key == "joints":
            yield stamp, key, messages.joint_state(record)
        elif key == "odometry":
            yield stamp, key, messages.odometry(record)
        elif key == "depth":
            assert camera is not None
            yield stamp, key, messages.depth_image(record, camera.encoding)
        elif key == "camera_info":
            yield stamp, key, messages.camera_info(stamp, info)
        elif key == "rgb":
            assert rgb is not None
            yield stamp, key, messages.rgb_image(record, rgb.encoding)
        elif key == "rgb_info":
            yield stamp, key, messages.camera_info(stamp, info_rgb)
        else:  # the motor transform mount -> moving part (the laser itself when flat)
            assert actuated is not None and actuated.actuation is not None
            T = np.eye(4)
            T[:3, :3] = Rotation.from_rotvec([float(record.positions[0]), 0.0, 0.0]).as_matrix()
            a = actuated.actuation
            moving = a.moving_frame or a.laser_frame or "tilt_laser"
            yield stamp, key, messages.tf([messages.transform(stamp, actuated.frame, moving, T)])


def _ns(stamp: float) -> int:
    sec = math.floor(stamp)
    return int(sec) * 1_000_000_000 + round((stamp - sec) * 1e9)


# -- the three writers -------------------------------------------------------------------


def _write_bag(survey: SimulatedSurvey, path: Path, compression: str, progress: Progress) -> None:
    from rosbags.rosbag1 import Writer, WriterError

    messages = _Messages(1)
    try:
        with atomic_path(path) as tmp:
            tmp.unlink()
            writer = Writer(tmp)
            if compression == "lz4":
                writer.set_compression(Writer.CompressionFormat.LZ4)
            elif compression == "bz2":
                writer.set_compression(Writer.CompressionFormat.BZ2)
            elif compression != "none":
                raise ExportError(
                    f"a ROS1 bag takes compression none, lz4 or bz2, not '{compression}'"
                )
            with writer:
                conns = {
                    key: writer.add_connection(
                        topic,
                        msgtype,
                        typestore=messages.store,
                        latching=1 if key == "tf_static" else None,
                    )
                    for key, (topic, msgtype) in _topics(survey).items()
                }
                types = _topics(survey)
                for stamp, key, msg in _stream(survey, messages):
                    writer.write(conns[key], _ns(stamp), messages.serialize(msg, types[key][1]))
                    if progress is not None:
                        progress(1)
    except WriterError as err:
        raise ExportError(f"cannot write {path}: {err}") from err


def _qos_static() -> list[Any]:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(sec=0, nsec=0)
    return [
        Qos(
            QosHistory.KEEP_LAST,
            1,
            QosReliability.RELIABLE,
            QosDurability.TRANSIENT_LOCAL,
            zero,
            zero,
            QosLiveliness.AUTOMATIC,
            zero,
            False,
        )
    ]


def _write_ros2(
    survey: SimulatedSurvey, path: Path, storage: str, compression: str, progress: Progress
) -> None:
    from rosbags.rosbag2 import (
        CompressionFormat,
        CompressionMode,
        StoragePlugin,
        Writer,
        WriterError,
    )

    messages = _Messages(2)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    try:
        # rosbags names the storage file after the bag folder: build it under its final name
        # in a private staging folder, then swap it in with atomic_dir
        with tempfile.TemporaryDirectory(prefix=f".{path.name}.staging.", dir=path.parent) as stage:
            staged = Path(stage) / path.name
            writer = Writer(staged, version=Writer.VERSION_LATEST, storage_plugin=plugin)
            if compression == "zstd":
                writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
            elif compression != "none":
                raise ExportError(f"a ROS2 bag takes compression none or zstd, not '{compression}'")
            with writer:
                types = _topics(survey)
                conns = {
                    key: writer.add_connection(
                        topic,
                        msgtype,
                        typestore=messages.store,
                        offered_qos_profiles=_qos_static() if key == "tf_static" else (),
                    )
                    for key, (topic, msgtype) in types.items()
                }
                for stamp, key, msg in _stream(survey, messages):
                    writer.write(conns[key], _ns(stamp), messages.serialize(msg, types[key][1]))
                    if progress is not None:
                        progress(1)
            with atomic_dir(path) as tmp:
                mask = os.umask(0)
                os.umask(mask)
                os.chmod(tmp, 0o777 & ~mask)
                for item in staged.iterdir():
                    os.replace(item, tmp / item.name)
    except WriterError as err:
        raise ExportError(f"cannot write {path}: {err}") from err


def _write_mcap(survey: SimulatedSurvey, path: Path, compression: str, progress: Progress) -> None:
    from mcap.writer import CompressionType, Writer

    kinds = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
    if compression not in kinds:
        raise ExportError(f"an MCAP file takes compression none, lz4 or zstd, not '{compression}'")
    messages = _Messages(2)
    types = _topics(survey)
    with atomic_path(path) as tmp, tmp.open("wb") as stream:
        writer = Writer(stream, compression=kinds[compression])
        writer.start(profile="ros2", library="lasermap simulate")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for key, (topic, msgtype) in types.items():
            if msgtype not in schemas:
                msgdef, _ = messages.store.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=msgdef.encode("utf-8")
                )
            metadata = {}
            if key == "tf_static":
                metadata["offered_qos_profiles"] = (
                    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
                )
            channels[key] = writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schemas[msgtype], metadata=metadata
            )
        for seq, (stamp, key, msg) in enumerate(_stream(survey, messages)):
            ns = _ns(stamp)
            writer.add_message(
                channel_id=channels[key],
                log_time=ns,
                publish_time=ns,
                data=messages.serialize(msg, types[key][1]),
                sequence=seq,
            )
            if progress is not None:
                progress(1)
        writer.finish()


# -- ground truth ---------------------------------------------------------------------


def write_ply_mesh(
    path: str | os.PathLike[str], vertices: NDArray[np.float64], triangles: NDArray[np.int64]
) -> Path:
    """A binary little-endian PLY triangle mesh (float32 vertices, int32 faces), atomically."""
    v = np.asarray(vertices, dtype="<f4").reshape(-1, 3)
    f = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment lasermap simulated scene (static)\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    faces = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = f
    with atomic_path(path) as tmp:
        tmp.write_bytes(header + v.tobytes() + faces.tobytes())
    return Path(path)


def message_count(survey: SimulatedSurvey) -> int:
    n = 1 + len(survey.profiler_scans) + len(survey.scanner_slices) + len(survey.odometry)
    n += 2 * len(survey.depth_frames) + 2 * len(survey.rgb_frames)
    return n + len(survey.actuated_scans) + 2 * len(survey.joint_states)


_COMPRESSIONS_BY_FORMAT = {
    "bag": ("none", "lz4", "bz2"),
    "ros2": ("none", "zstd"),
    "mcap": ("none", "lz4", "zstd"),
}
_FORMAT_NAMES = {"bag": "a ROS1 bag", "ros2": "a ROS2 bag", "mcap": "an MCAP file"}


def check_log_options(fmt: str, compression: str = "none", storage: str = "mcap") -> None:
    """Raise `ExportError` unless ``fmt``/``compression``/``storage`` can be written."""
    if fmt not in LOG_FORMATS:
        raise ExportError(f"unknown log format '{fmt}' (known: {', '.join(LOG_FORMATS)})")
    allowed = _COMPRESSIONS_BY_FORMAT[fmt]
    if compression not in allowed:
        raise ExportError(
            f"{_FORMAT_NAMES[fmt]} takes compression {', '.join(allowed[:-1])} or {allowed[-1]}, "
            f"not '{compression}'"
        )
    if storage not in ("mcap", "sqlite3"):
        raise ExportError(f"unknown ROS2 storage '{storage}' (known: mcap, sqlite3)")


def write_survey(
    survey: SimulatedSurvey,
    out_dir: str | os.PathLike[str],
    fmt: str = "bag",
    *,
    compression: str = "none",
    storage: str = "mcap",
    progress: Progress = None,
) -> Path:
    """Write the log (``fmt`` bag | ros2 | mcap) and the ground truth into ``out_dir``.

    ``compression``: bag → none | lz4 | bz2 (chunks); ros2 → none | zstd (file);
    mcap → none | lz4 | zstd (chunks). ``storage`` (ros2 only): mcap | sqlite3.
    Returns the log's path; ``progress`` advances by messages written.
    """
    check_log_options(fmt, compression, storage)
    out = Path(out_dir)
    path = log_path(out, fmt)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ExportError(f"cannot create {out}: {err.strerror or err}") from err
    if fmt == "bag":
        _write_bag(survey, path, compression, progress)
    elif fmt == "ros2":
        _write_ros2(survey, path, storage, compression, progress)
    else:
        _write_mcap(survey, path, compression, progress)
    write_ground_truth(survey, out)
    info = {
        "log": path.name,
        "format": fmt,
        "compression": compression,
        "storage": storage if fmt == "ros2" else None,
        "seed": survey.config.seed,
        "config": survey.config.model_dump(exclude=_unset_optional(survey)),
        "messages": message_count(survey),
        "counts": {k: v for k, v in survey.summary.items() if not k.startswith("_")},
        "frames": _frames(survey),
        "ground_truth": {
            "trajectory": "gt_trajectory.tum",
            "rig": "gt_rig.yaml",
            "scene": "gt_scene.ply",
            "occupancy": "gt_occupancy.yaml",
            "occupancy_rule": "the profiler's plane: unknown if never observed; occupied where a "
            "beam ended; else free (noise-free profiler beams of the static scene, true poses)",
            "navigation": "gt_navigation.yaml",
            "navigation_rule": f"the robot's band ({NAVIGATION_BAND[0]}, {NAVIGATION_BAND[1]}] m "
            "over the floor: occupied where a static surface lies in it, free where the walked "
            "path reaches without crossing one, else unknown (Scene.band_truth)",
        },
    }
    atomic_write_text(out / "survey.json", json.dumps(info, indent=2) + "\n")
    return path


def _frames(survey: SimulatedSurvey) -> dict[str, str]:
    """What the world frame of the ground truth is (a second walk's is its first walk's)."""
    world = "building floor moved so that the first gt pose is at x=y=0, yaw=0"
    seed = survey.config.scene_seed
    if seed is not None:
        world = (
            f"the world frame of the first walk (seed {seed}, same duration, route "
            f"{survey.config.scene_route or survey.config.route}): building floor moved so that "
            "its first gt pose is at x=y=0, yaw=0"
        )
    return {"world": world, "base": survey.gt_rig.base_frame}


def _unset_optional(survey: SimulatedSurvey) -> set[str]:
    """Options left out of survey.json when off, so that it reads as before them."""
    config = survey.config
    unset = {"depth_camera"} if config.depth_camera is None else set()
    if not config.hard_cases:
        unset.add("hard_cases")
    if config.scene_seed is None:
        unset |= {"scene_seed", "scene_route"}
    if config.profiler_tilt_deg == (0.0, 0.0):
        unset.add("profiler_tilt_deg")
    if config.scanner_clock_offset == 0.0:
        unset.add("scanner_clock_offset")
    if config.rgb_camera is None:
        unset.add("rgb_camera")
    return unset


def navigation_truth(survey: SimulatedSurvey) -> OccupancyGrid:
    """The true navigation map of the robot's band `NAVIGATION_BAND` over the floor, at the
    occupancy resolution: what `lasermap export-map`'s navigation map should show."""
    vertices, _ = survey.scene.mesh(cylinder_segments=8)
    floor = float(survey.scene.z_min)
    return survey.scene.band_truth(
        tuple(vertices[:, :2].min(axis=0) - 1.0),
        tuple(vertices[:, :2].max(axis=0) + 1.0),
        survey.config.occupancy_resolution,
        floor + NAVIGATION_BAND[0],
        floor + NAVIGATION_BAND[1],
        survey.gt_trajectory.translations[:, :2],
    )


def write_ground_truth(survey: SimulatedSurvey, out_dir: str | os.PathLike[str]) -> None:
    """gt_trajectory.tum, gt_rig.yaml, gt_scene.ply, gt_occupancy.pgm/.yaml (the profiler's
    plane) and gt_navigation.pgm/.yaml (the robot's band) in ``out_dir``."""
    out = Path(out_dir)
    write_tum(out / "gt_trajectory.tum", survey.gt_trajectory)
    write_rig(
        out / "gt_rig.yaml",
        survey.gt_rig,
        header="true extrinsics of the simulated rig "
        "(the log's /tf_static carries a perturbed guess)",
    )
    vertices, triangles = survey.scene.mesh()
    write_ply_mesh(out / "gt_scene.ply", vertices, triangles)
    write_map_server(out / "gt_occupancy.yaml", survey.gt_occupancy)
    write_map_server(out / "gt_navigation.yaml", navigation_truth(survey))
