"""Reading and writing data: depth files, KITTI and AirSim LiDAR, Middlebury, the drone data set, shipped samples.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "depth_files": ".depth_files",
    "DEPTH_SUFFIXES": ".depth_files",
    "read_depth": ".depth_files",
    "iter_depth": ".depth_files",
    "load_sequence": ".depth_files",
    "find_rgbd_pairs": ".depth_files",
    "find_rgbd_set": ".depth_files",
    "data_sets": ".depth_files",
    "RGBDSet": ".depth_files",
    "read_rgbd_pair": ".depth_files",
    "drone_set": ".drone_set",
    "Frame": ".drone_set",
    "DroneSet": ".drone_set",
    "read_yolo_labels": ".drone_set",
    "load_drone_set": ".drone_set",
    "formats": ".formats",
    "middlebury": ".middlebury",
    "MOTORCYCLE_F_PX": ".middlebury",
    "MOTORCYCLE_BASELINE_MM": ".middlebury",
    "MOTORCYCLE_DOFFS_PX": ".middlebury",
    "middlebury_motorcycle": ".middlebury",
    "samples": ".samples",
    "DEMO_FILE": ".samples",
    "FLIGHT_FILE": ".samples",
    "DRONES_FILE": ".samples",
    "Box": ".samples",
    "Room": ".samples",
    "render_depth": ".samples",
    "demo_scene": ".samples",
    "make_demo_sequence": ".samples",
    "save_sequence": ".samples",
    "demo_sequence": ".samples",
    "demo_sequence_path": ".samples",
    "Flight": ".samples",
    "save_flight": ".samples",
    "load_flight": ".samples",
    "demo_flight": ".samples",
    "DroneFrames": ".samples",
    "load_drone_frames": ".samples",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
