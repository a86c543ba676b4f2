"""Readers for the LiDAR data users have (SPEC §5): KITTI frames and AirSim ``getLidarData`` responses.

Each reader returns points plus the 4×4 transform into the camera's optical frame and the camera, so that
``fastobstacle.project_points(frame.points, frame.T_cam_from_velo, frame.camera)`` is the whole pipeline.
"""

from __future__ import annotations

from fastobstacle.io.formats.airsim import T_OPTICAL_FROM_NED, AirSimLidar, Pose, lidar_points, read_airsim_lidar
from fastobstacle.io.formats.kitti import KittiCalib, KittiFrame, load_kitti_frame, read_calib, read_velodyne

__all__ = [
    "T_OPTICAL_FROM_NED",
    "AirSimLidar",
    "KittiCalib",
    "KittiFrame",
    "Pose",
    "lidar_points",
    "load_kitti_frame",
    "read_airsim_lidar",
    "read_calib",
    "read_velodyne",
]
