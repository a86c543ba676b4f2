"""The ``fastobstacle`` command: parsing and printing only; the work is the library's.

Commands (one module each): ``demo``, ``detect`` (:mod:`.obstacles`); ``detect-drones``, ``darknet2onnx``,
``lidar-view`` (:mod:`.drones`); ``eval depth | detect | flights`` (:mod:`.eval`); ``sim depth | approach |
flights | drones`` (:mod:`.sim`); ``fly sim | tello | soak`` (:mod:`.fly`); and the hidden ``dev samples``
(:mod:`.dev`). Sizes are ``WxH`` everywhere (:func:`fastobstacle.cli._args.parse_size`).

Exit status: 0 done; 1 a runtime failure (a :class:`fastobstacle.FastObstacleError`, an ``OSError`` or a missing
optional package), printed as one line — ``-v`` adds the traceback; 2 a usage error (argparse's). Any other
exception is a bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import logging
import sys
import traceback

from fastobstacle import __version__
from fastobstacle._extras import MissingExtraError, install_hint

log = logging.getLogger("fastobstacle.cli")

#: The commands in the order of ``--help`` (``dev`` is left out of the list: it is for maintainers).
COMMANDS = ("demo", "detect", "detect-drones", "darknet2onnx", "lidar-view", "eval", "sim", "fly")


def _common() -> argparse.ArgumentParser:
    """Options every command takes too (after its name): ``-v``."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                   help="log progress details; on an error, print its traceback")
    return p


def build_parser() -> argparse.ArgumentParser:
    from fastobstacle.cli import dev, drones, eval as eval_, fly, obstacles, sim

    common = _common()
    ap = argparse.ArgumentParser(prog="fastobstacle", description="Real-time obstacle detection for small drones.")
    ap.add_argument("--version", action="version", version=f"fastobstacle {__version__}",
                    help="print the version and exit")
    ap.add_argument("-v", "--verbose", action="store_true", help="log progress details; on an error, print its traceback")
    sub = ap.add_subparsers(dest="command", required=True, metavar="{" + ",".join(COMMANDS) + "}")
    obstacles.add_parsers(sub, common)
    drones.add_parsers(sub, common)
    eval_.add_parsers(sub, common)
    sim.add_parsers(sub, common)
    fly.add_parsers(sub, common)
    dev.add_parsers(sub, common)
    return ap


def _missing_module(exc: BaseException) -> str | None:
    """The top-level name of the optional module whose absence caused ``exc``, if it is one we know."""
    seen = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        name = getattr(e, "name", None) if isinstance(e, ImportError) else None
        if name and install_hint(name) is not None:
            return name.split(".")[0]
        e = e.__cause__ or e.__context__
    return None


def _exit_code(exc: SystemExit) -> int:
    return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)


def _fail(message: str, exc: BaseException, verbose: bool) -> int:
    if verbose:
        traceback.print_exception(exc)
    print(f"fastobstacle: error: {message}", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    """Runs the command; returns the exit status (0, 1 runtime failure, 2 usage error)."""
    from fastobstacle.errors import FastObstacleError

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:   # --help, --version, usage errors: argparse has printed why
        return _exit_code(exc)
    verbose = bool(getattr(args, "verbose", False))
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except SystemExit as exc:   # a command's own parser.error(): a usage error
        return _exit_code(exc)
    except KeyboardInterrupt:
        print("fastobstacle: interrupted", file=sys.stderr)
        return 130
    except MissingExtraError as exc:   # the library already says what to install
        return _fail(str(exc), exc, verbose)
    except ImportError as exc:
        module = _missing_module(exc)
        if module is None:
            raise   # not an optional extra: a bug, with its traceback
        return _fail(f"{exc} — this needs the optional package {module!r}: {install_hint(module)}",
                     exc, verbose)
    except (FastObstacleError, OSError) as exc:
        return _fail(str(exc) or type(exc).__name__, exc, verbose)


__all__ = ["build_parser", "main"]
