"""``fastobstacle dev samples depth | flight | drones OUT``: remake the shipped sample data (hidden: for
maintainers; flight and drones need the sim extra)."""

from __future__ import annotations

import argparse
from pathlib import Path

from fastobstacle.cli._args import positive_int


def cmd_samples(args: argparse.Namespace) -> int:
    if args.what == "flight":
        from fastobstacle.io.samples import save_flight
        from fastobstacle.sim.samples import make_demo_flight

        fl = make_demo_flight(seed=args.seed)
        save_flight(args.out, fl.frames, fl.fps, fl.obstacle_ahead, fl.description)
    elif args.what == "drones":
        from fastobstacle.sim.samples import make_drone_frames

        make_drone_frames(args.out, seed=args.seed, count=args.count)
    else:
        from fastobstacle.io.samples import make_demo_sequence, save_sequence

        save_sequence(args.out, make_demo_sequence())
    print(f"wrote {args.out}")
    return 0


def add_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    dev = sub.add_parser("dev", parents=[common], description="Maintainers' commands.")
    devsub = dev.add_subparsers(dest="dev_command", required=True, metavar="{samples}")
    s = devsub.add_parser("samples", parents=[common], help="remake the shipped sample data",
                          description="Remakes the package's sample data files (python/fastobstacle/data/).")
    ssub = s.add_subparsers(dest="what", required=True, metavar="{depth,flight,drones}")
    d = ssub.add_parser("depth", parents=[common], help="the analytic depth sequence of `demo --depth-only`")
    d.add_argument("out", type=Path, help="the .npz to write (shipped: data/demo_depth.npz)")
    f = ssub.add_parser("flight", parents=[common], help="the simulated RGB flight of `fastobstacle demo` (needs the sim extra)")
    f.add_argument("out", type=Path, help="the .npz to write (shipped: data/demo_flight.npz)")
    f.add_argument("--seed", type=int, default=9, help="flight seed (default: %(default)s, the shipped one)")
    r = ssub.add_parser("drones", parents=[common], help="the RGB + LiDAR frames of `fastobstacle detect-drones` (needs the sim extra)")
    r.add_argument("out", type=Path, help="the .npz to write (shipped: data/demo_drones.npz)")
    r.add_argument("--seed", type=int, default=21, help="drone-set seed (default: %(default)s, the shipped one)")
    r.add_argument("--count", type=positive_int, default=6, help="frames (default: %(default)s, the shipped count)")
    for p in (d, f, r):
        p.set_defaults(func=cmd_samples)
