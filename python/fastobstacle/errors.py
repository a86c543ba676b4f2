"""The one exception hierarchy of fastobstacle.

- :class:`FastObstacleError` — the root: catch it to catch everything the library raises on purpose.
- :class:`InvalidInputError` (also a ``ValueError``) — an argument was wrong; the message names it.
  :class:`ModelNotFoundError` (also a ``FileNotFoundError``) when no model file is where one was given.
- :class:`InternalError` — a bug of ours (a Rust panic turned into an exception); please report it.
- :class:`TelloLinkError` (also a ``RuntimeError``) — the drone link could not do what was asked;
  :class:`TelloCommandError` when the drone answered something else, :class:`TelloTimeout` when it did not answer.

Wrong *types* (a string where a number belongs) raise the built-in ``TypeError``.
"""

from __future__ import annotations

from fastobstacle._core import FastObstacleError, InternalError, InvalidInputError


class ModelNotFoundError(InvalidInputError, FileNotFoundError):
    """No model file where one was given: an :class:`InvalidInputError` (the argument was wrong) and a
    ``FileNotFoundError``."""


class ModelDownloadError(FastObstacleError, OSError):
    """A published model (``DepthModel.from_pretrained``) could not be fetched; :class:`ChecksumError` when the
    file came but is not the one its registry entry names (it is deleted, never loaded)."""


class ChecksumError(ModelDownloadError):
    """A downloaded or cached model file fails its SHA-256 check."""


class TelloLinkError(FastObstacleError, RuntimeError):
    """The link could not do what was asked (not connected, djitellopy already initialised, …)."""


class TelloCommandError(TelloLinkError):
    """The drone answered a command with something other than the expected reply."""


class TelloTimeout(TelloLinkError):
    """No reply came within the command's time-out."""


__all__ = ["ChecksumError", "FastObstacleError", "InternalError", "InvalidInputError", "ModelDownloadError",
           "ModelNotFoundError", "TelloCommandError", "TelloLinkError", "TelloTimeout"]
