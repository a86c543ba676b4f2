"""The paper's 0.5 s rule: online (:class:`Debouncer`) and offline (:func:`debounce_events`)."""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np
from fastobstacle._validate import check_number


@dataclass(frozen=True)
class DebounceConfig:
    #: The raw decision must say "obstacle" this long before the obstacle is confirmed (the paper's 0.5 s).
    on_after_s: float = 0.5
    #: … and "clear" this long before it is released (hysteresis; 0.5 s by default too).
    off_after_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("on_after_s", "off_after_s"):
            check_number(getattr(self, name), name, min=0)


#: Seconds of floating-point slack in duration comparisons.
_TIME_EPS = 1e-9


class Debouncer:
    """Turns raw per-frame decisions into a confirmed state with the 0.5 s rule and hysteresis."""

    def __init__(self, config: DebounceConfig = DebounceConfig()) -> None:
        self.config = config
        self.confirmed = False
        self._since: float | None = None  # when the raw decision started to disagree with ``confirmed``

    def update(self, raw: bool, t: float) -> bool:
        """Feeds the decision of the frame captured at ``t``; returns the confirmed state."""
        if raw == self.confirmed:
            self._since = None
            return self.confirmed
        if self._since is None:
            self._since = t
        need = self.config.on_after_s if raw else self.config.off_after_s
        # The tolerance keeps frame times like 2.3 − 2.0 (= 0.2999…) from missing an exact 0.3 s.
        if t - self._since >= need - _TIME_EPS:
            self.confirmed = raw
            self._since = None
        return self.confirmed


def debounce_events(times: np.ndarray, raw: np.ndarray, min_duration: float = 0.5) -> np.ndarray:
    """Offline version for evaluation: ``raw`` with every run (of True or False) shorter than
    ``min_duration`` seconds merged into its surroundings — the paper's "events under 0.5 s are ignored"."""
    times = np.asarray(times, float)
    out = np.asarray(raw, bool).copy()
    if out.size == 0:
        return out
    # Short obstacle events are removed first, then short gaps between obstacle events are filled.
    for value in (True, False):
        i = 0
        while i < out.size:
            j = i
            while j + 1 < out.size and out[j + 1] == out[i]:
                j += 1
            end = times[j + 1] if j + 1 < out.size else times[j] + (times[j] - times[j - 1] if j > 0 else 0.0)
            if out[i] == value and end - times[i] < min_duration - _TIME_EPS and not (value is False and (i == 0 or j == out.size - 1)):
                out[i:j + 1] = not value
            i = j + 1
    return out
