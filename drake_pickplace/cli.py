"""``drake-pickplace``: learned arc-length value functions for pick-and-place."""

from __future__ import annotations

import argparse

from drake_base.cli_support import positive_int, run_main


def _cmd_robots(args: argparse.Namespace) -> int:
    from drake_base.robots import get_robot, known_robots

    names = [args.robot] if args.robot else known_robots()
    for name in names:
        print(get_robot(name).describe())
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from drake_pickplace.dataset import DatasetConfig, DatasetWriter, load_dataset, summarize

    config = DatasetConfig(robot=args.robot, pairs=args.pairs, box=args.box, starts=args.starts,
                           ik_seeds=args.ik_seeds, solver=args.solver, seed=args.seed,
                           chunk_size=args.chunk_size)
    writer = DatasetWriter(config, args.out)  # validates everything before any work
    path = writer.run(workers=args.workers, engine=args.engine, scheduler=args.scheduler)
    for line in summarize(*load_dataset(path)):
        print(line)
    print(f"wrote {path}")
    return 0


def _cmd_dataset_benchmark(args: argparse.Namespace) -> int:
    from drake_pickplace.dataset_benchmark import run_dataset_benchmark

    run_dataset_benchmark(args.robots, args.pairs, args.out_dir, seed=args.seed,
                          starts_list=args.starts, trajectory_pairs=args.trajectory_pairs)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-pickplace", description=__doc__)
    sub = parser.add_subparsers(title="subcommands", metavar="COMMAND")
    p = sub.add_parser("robots", help="print each robot's joints and limits")
    p.add_argument("--robot", help="only this robot")
    p.set_defaults(func=_cmd_robots)

    p = sub.add_parser("dataset", help="ground-truth arc lengths between end-effector positions")
    p.add_argument("--robot", required=True)
    p.add_argument("--pairs", type=positive_int, required=True)
    p.add_argument("--out", required=True, help="the .npz file to write")
    p.add_argument("--box", default="seed", help="task-space box: seed or tabletop")
    p.add_argument("--starts", type=positive_int, default=4, help="solver starts per pair")
    p.add_argument("--ik-seeds", type=positive_int, default=128,
                   help="random IK seeds per end point that the starts are drawn from")
    p.add_argument("--solver", default="snopt", help="snopt or ipopt")
    p.add_argument("--workers", type=positive_int, default=None, help="default: all cores")
    p.add_argument("--engine", default="local", help="local or dask")
    p.add_argument("--scheduler", default=None,
                   help="dask scheduler address (default: $DASK_SCHEDULER_ADDRESS or a local "
                        "cluster)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk-size", type=positive_int, default=50,
                   help="pairs per resumable unit of work")
    p.set_defaults(func=_cmd_dataset)

    p = sub.add_parser("dataset-benchmark",
                       help="throughput, success rate, starts-vs-value and eq. 4.1 agreement")
    p.add_argument("--robots", nargs="+", default=["panda", "ur5e"])
    p.add_argument("--pairs", type=positive_int, default=200)
    p.add_argument("--starts", type=positive_int, nargs="+", default=[1, 4, 16, 64])
    p.add_argument("--trajectory-pairs", type=positive_int, default=20,
                   help="pairs also solved with the full trajectory optimisation")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out-dir", default="out/dataset_benchmark")
    p.set_defaults(func=_cmd_dataset_benchmark)
    return parser


def main(argv=None) -> int:
    return run_main(build_parser(), argv)
