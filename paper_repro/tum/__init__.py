"""The dataset boundary: TUM RGB-D files, timestamp association, the sequence registry, downloads."""

from paper_repro.tum.associate import associate
from paper_repro.tum.files import (
    FrameList,
    IMUData,
    Trajectory,
    load_depth,
    load_rgb,
    read_accelerometer,
    read_frame_list,
    read_groundtruth,
    read_imu,
    read_trajectory,
    write_depth,
    write_frame_list,
    write_imu,
    write_rgb,
    write_trajectory,
)
from paper_repro.tum.sequences import CAMERAS, SEQUENCES, Camera, SequenceInfo, get_sequence

__all__ = [
    "CAMERAS",
    "SEQUENCES",
    "Camera",
    "FrameList",
    "IMUData",
    "SequenceInfo",
    "Trajectory",
    "associate",
    "get_sequence",
    "load_depth",
    "load_rgb",
    "read_accelerometer",
    "read_frame_list",
    "read_groundtruth",
    "read_imu",
    "read_trajectory",
    "write_depth",
    "write_frame_list",
    "write_imu",
    "write_rgb",
    "write_trajectory",
]
