"""Flying: the real-time loop (:mod:`.pipeline`), the Tello link (:mod:`.tello`), FakeTello (:mod:`.fake_tello`),
the recorder, the simulated closed loop, manual flight and the soak test. Needs the ``tello`` extra.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "closed_loop": ".closed_loop",
    "SimHooks": ".closed_loop",
    "Scenario": ".closed_loop",
    "scenarios": ".closed_loop",
    "SCENARIO_KINDS": ".closed_loop",
    "scenario_set": ".closed_loop",
    "FlyConfig": ".closed_loop",
    "RunResult": ".closed_loop",
    "SimSession": ".closed_loop",
    "summarize": ".closed_loop",
    "sim_report": ".closed_loop",
    "sim_flight_source": ".closed_loop",
    "fake_tello": ".fake_tello",
    "manual": ".manual",
    "KEY_SPEED": ".manual",
    "gui_available": ".manual",
    "rc_from_key": ".manual",
    "KeyPilot": ".manual",
    "fly_tello": ".manual",
    "pipeline": ".pipeline",
    "recorder": ".recorder",
    "FlightRecorder": ".recorder",
    "records": ".records",
    "FrameLine": ".records",
    "StateLine": ".records",
    "ErrorLine": ".records",
    "CommandLine": ".records",
    "PoseLine": ".records",
    "SummaryLine": ".records",
    "soak": ".soak",
    "tello": ".tello",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
