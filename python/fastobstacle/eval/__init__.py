"""Benchmark runners (depth, drone detection, SPEC §8's flights); the metrics live in their domains.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "demo": ".demo",
    "monocular_demo": ".demo",
    "depth": ".depth",
    "evaluate": ".depth",
    "baselines": ".depth",
    "format_table": ".depth",
    "write_json": ".depth",
    "detect": ".detect",
    "AP_CONF": ".detect",
    "DISTANCE_BINS": ".detect",
    "THESIS": ".detect",
    "DroneSet": ".detect",
    "Frame": ".detect",
    "evaluate_inputs": ".detect",
    "evaluate_drone_set": ".detect",
    "CHUNK_FRAMES": ".detect",
    "load_drone_set": ".detect",
    "read_yolo_labels": ".detect",
    "recall_plot": ".detect",
    "write_report": ".detect",
    "INPUTS": ".detect",
    "flights": ".flights",
    "COUNTS": ".flights",
    "PAPER": ".flights",
    "DEFAULT_MODES": ".flights",
    "SOURCES": ".flights",
    "FlightVerdict": ".flights",
    "verdict": ".flights",
    "flight_plan": ".flights",
    "evaluate_flights": ".flights",
    "confusion": ".flights",
    "format_tables": ".flights",
    "FlightSpec": ".flights",
    "run_flight": ".flights",
    "sweep": ".sweep",
    "Sweep": ".sweep",
    "plan_sweep": ".sweep",
    "run_sweep": ".sweep",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
