"""A real DJI Tello through djitellopy 2.5 (:class:`TelloLink`) and its adapter for the loop.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "controller": ".controller",
    "RcLink": ".controller",
    "TelloController": ".controller",
    "LandingConfig": ".controller",
    "LandingReport": ".controller",
    "link": ".link",
    "TELLO_ADDRESS": ".link",
    "TelloLinkConfig": ".link",
    "clamp_rc": ".link",
    "LinkHealth": ".link",
    "LinkEvent": ".link",
    "TelloLink": ".link",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
