"""``drake-pickplace``: learned arc-length value functions for pick-and-place."""

from __future__ import annotations

import argparse
import os
import sys

from drake_base.atomic_io import check_writable
from drake_base.cli_support import add_subcommand, positive_float, positive_int, run_main
from drake_base.reproduce import add_reproduce_arguments, results_folder, run_stages
from drake_base.robots import get_robot


def _cmd_robots(args: argparse.Namespace) -> int:
    from drake_base.robots import known_robots

    names = [args.robot] if args.robot else known_robots()
    for name in names:
        print(get_robot(name).describe())
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from drake_pickplace.ground_truth.dataset import (
        DatasetConfig,
        DatasetWriter,
        load_dataset,
        summarize,
    )

    config = DatasetConfig(robot=args.robot, pairs=args.pairs, box=args.box, starts=args.starts,
                           ik_seeds=args.ik_seeds, solver=args.solver, seed=args.seed,
                           chunk_size=args.chunk_size)
    writer = DatasetWriter(config, args.out)  # validates everything before any work
    path = writer.run(workers=args.workers, engine=args.engine, scheduler=args.scheduler)
    for line in summarize(*load_dataset(path)):
        print(line)
    print(f"wrote {path}")
    return 0


def _cmd_cost_to_go_dataset(args: argparse.Namespace) -> int:
    from drake_pickplace.ground_truth.cost_to_go_dataset import (
        CostToGoConfig,
        CostToGoWriter,
        load_cost_to_go_dataset,
        summarize,
    )

    config = CostToGoConfig(robot=args.robot, samples=args.samples, box=args.box, seed=args.seed,
                            configurations_per_target=args.configurations_per_target,
                            ik_starts=args.ik_starts, refine_starts=args.refine_starts,
                            chunk_size=args.chunk_size)
    writer = CostToGoWriter(config, args.out)  # validates everything before any work
    path = writer.run(workers=args.workers, engine=args.engine, scheduler=args.scheduler)
    print(summarize(*load_cost_to_go_dataset(path)))
    print(f"wrote {path}")
    return 0


def _cmd_dataset_benchmark(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.dataset_benchmark import run_dataset_benchmark

    run_dataset_benchmark(args.robots, args.pairs, args.out_dir, seed=args.seed,
                          starts_list=args.starts, trajectory_pairs=args.trajectory_pairs)
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from drake_pickplace.ground_truth.dataset import load_datasets
    from drake_pickplace.learning.checkpoints import save_checkpoint
    from drake_pickplace.learning.training import TrainConfig, train

    get_robot(args.robot)
    check_writable(args.out)
    config = TrainConfig(model=args.model, max_epochs=args.epochs,
                         patience=None if args.no_early_stopping else args.patience,
                         seed=args.seed, diagonal=args.diagonal, hidden=args.hidden,
                         features=args.features, symmetric=args.symmetric,
                         learning_rate=args.learning_rate, lr_schedule=args.lr_schedule,
                         batch_size=args.batch_size, loss=args.loss,
                         displacement=args.displacement)
    config.model_kwargs()  # a wrong option fails here, before the data is read
    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)
    data, metas = load_datasets(args.data)
    if metas[0].get("robot") != args.robot:
        raise ValueError(f"dataset {args.data[0]!r} is for robot {metas[0].get('robot')!r}, "
                         f"not {args.robot!r}")
    model, kwargs, metrics, _ = train(data, config)
    training = {"data": [str(path) for path in args.data], "dataset_meta": metas,
                "command": args.command_line}
    save_checkpoint(args.out, model, args.robot, kwargs, metrics, training)
    for split in ("train", "validation", "test"):
        m = metrics[split]
        print(f"{split:>10}: mse {m['mse']:.5f} rad^2, median relative error "
              f"{100 * m['median_relative']:.2f}%")
    print(f"wrote {args.out} ({metrics['epochs']} epochs, {metrics['train_seconds']:.0f} s)")
    return 0


def _cmd_train_cost_to_go(args: argparse.Namespace) -> int:
    from drake_pickplace.ground_truth.cost_to_go_dataset import load_cost_to_go_dataset
    from drake_pickplace.learning.cost_to_go import (
        CostToGoTrainConfig,
        save_cost_to_go,
        train_cost_to_go,
    )

    get_robot(args.robot)
    check_writable(args.out)
    data, meta = load_cost_to_go_dataset(args.data)
    heldout, heldout_meta = (None, None) if args.heldout is None else \
        load_cost_to_go_dataset(args.heldout)
    for path, m in ((args.data, meta), (args.heldout, heldout_meta)):
        if m is not None and m.get("robot") != args.robot:
            raise ValueError(f"dataset {path!r} is for robot {m.get('robot')!r}, "
                             f"not {args.robot!r}")
    config = CostToGoTrainConfig(hidden=args.hidden, layers=args.layers,
                                 learning_rate=args.learning_rate, batch_size=args.batch_size,
                                 max_epochs=args.epochs, patience=args.patience, seed=args.seed,
                                 threads=args.threads)
    cost, metrics = train_cost_to_go(data, args.robot, config, heldout)
    training = {"data": args.data, "heldout": args.heldout, "dataset_meta": meta,
                "command": args.command_line}
    save_cost_to_go(args.out, cost, training)
    for split in ("train", "validation", "heldout"):
        if split in metrics:
            m = metrics[split]
            print(f"{split:>10}: V median relative error {100 * m['median_relative']:.2f}% "
                  f"(p90 {100 * m['p90_relative']:.2f}%), MAE {m['mae']:.4f} rad, q* median "
                  f"error {m['q_star_median_error']:.4f} rad")
    print(f"wrote {args.out} ({metrics['epochs']} epochs, {metrics['train_seconds']:.0f} s)")
    return 0


def _cmd_value(args: argparse.Namespace) -> int:
    import numpy as np

    from drake_base.atomic_io import save_npz
    from drake_pickplace.learning.value_functions import get_cost

    get_robot(args.robot)
    check_writable(args.out)
    try:
        with np.load(args.query) as f:
            query = {name: f[name] for name in f.files}
    except FileNotFoundError:
        raise ValueError(f"--query {args.query!r} does not exist") from None
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"--query {args.query!r} is not a readable npz: {e}") from None
    for key in ("x_start", "x_goal"):
        if key not in query:
            raise ValueError(f"--query {args.query!r} lacks the array {key!r}")
        if query[key].ndim != 2 or query[key].shape[1] != 3:
            raise ValueError(f"--query {args.query!r}: {key} must be (N, 3), "
                             f"got {query[key].shape}")
        if not np.all(np.isfinite(query[key])):
            raise ValueError(f"--query {args.query!r}: {key} holds non-finite numbers")
    if len(query["x_start"]) != len(query["x_goal"]):
        raise ValueError(f"--query {args.query!r}: x_start and x_goal differ in length")
    cost = get_cost(args.robot, args.model, args.checkpoint)
    query["value"] = cost.arc_length(query["x_start"], query["x_goal"])
    save_npz(args.out, **query)
    print(f"wrote {len(query['value'])} values ({cost.units}) to {args.out}")
    return 0


def _cmd_value_benchmark(args: argparse.Namespace) -> int:
    from pathlib import Path

    from drake_base.tables import write_table
    from drake_pickplace.reports.value_report import (
        gradient_flow_figure,
        inference_benchmark,
        table_4_4,
    )

    out = Path(args.out_dir)
    table_4_4(args.robots, out)
    rows = []
    for robot in args.robots:
        r = inference_benchmark(robot, objects=args.objects, threads=args.threads)
        rows.append([robot, args.objects, r["points"], r["cost_matrix_ms"],
                     r["cost_matrix_p90_ms"], r["cost_matrix_cpu_ms"], r["matmul_ms"],
                     r["matmul_cpu_ms"], r["ratio"], r["cpu_ratio"], r["threads"],
                     r["load_1min"]])
        print(f"{robot}: {r['points']}x{r['points']} DeLaN cost matrix, median "
              f"{r['cost_matrix_ms']:.3f} ms (p90 {r['cost_matrix_p90_ms']:.3f} ms, CPU "
              f"{r['cost_matrix_cpu_ms']:.3f} ms); plain "
              f"{r['points'] ** 2}x{r['hidden']}x{r['hidden']} matmul {r['matmul_ms']:.3f} ms "
              f"(CPU {r['matmul_cpu_ms']:.3f} ms): ratio "
              f"{r['ratio']:.2f} ({r['cpu_ratio']:.2f} in CPU time), {r['threads']} threads, "
              f"load {r['load_1min']:.1f}")
        print(f"wrote {gradient_flow_figure(robot, out / f'gradient_flow_{robot}.png')}")
    write_table(out / "inference", ["robot", "objects", "points", "median_ms", "p90_ms",
                                    "cpu_median_ms", "matmul_median_ms", "matmul_cpu_median_ms",
                                    "ratio", "cpu_ratio", "threads", "load_1min"], rows,
                "DeLaN cost-matrix inference (CPU) beside a plain matmul of the same size")
    return 0


def _cmd_sequence(args: argparse.Namespace) -> int:
    from drake_base.atomic_io import save_json
    from drake_pickplace.learning.value_functions import get_cost
    from drake_pickplace.sequencing.sequence import sequence_layout
    from drake_pickplace.tasks import load_layout

    robot = get_robot(args.robot)
    check_writable(args.out)
    layout = load_layout(args.objects, robot)
    result = sequence_layout(layout, get_cost(args.robot, args.cost), args.time_limit)
    result.pop("matrix")
    save_json(args.out, {"robot": args.robot, **result})
    print(f"order {result['order']}, cost {result['cost']:.4f} {result['units']} "
          f"(cost matrix {1e3 * result['cost_time_s']:.2f} ms, routing "
          f"{1e3 * result['solve_time_s']:.1f} ms); wrote {args.out}")
    return 0


def _cmd_sequence_benchmark(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.sequencing_time import table_4_3

    for robot in args.robots:
        get_robot(robot)
        table_4_3(robot, args.sizes, args.out_dir, cost_name=args.cost, seed=args.seed)
    return 0


def _executor_settings(args):
    from drake_pickplace.execution.legs import ExecutorSettings

    return ExecutorSettings(tolerance=args.tolerance, max_steps=args.max_steps,
                            keep_pointing_down=args.keep_pointing_down,
                            w_rel_sweep=tuple(args.w_rel_sweep),
                            sweep_lookahead=args.sweep_lookahead, seed=args.seed)


def _cmd_plan(args: argparse.Namespace) -> int:
    from drake_pickplace.execution.planning import plan_layout
    from drake_pickplace.tasks import load_layout

    robot = get_robot(args.robot)
    check_writable(args.out)
    if args.html:
        check_writable(args.html, "--html")
    layout = load_layout(args.objects, robot)
    try:
        plan = plan_layout(robot, layout, args.sequencer, args.executor, _executor_settings(args))
    except RuntimeError as e:  # ExecutionError names the target; nothing is written
        print(f"drake-pickplace plan: failed: {e}", file=sys.stderr)
        return 1
    plan.save(args.out)
    if args.html:
        from drake_pickplace.reports.replay import write_plan_html

        write_plan_html(robot, plan, args.html)
    print(f"order {plan.order}: joint arc length {plan.arc_length:.3f} rad, execution "
          f"{plan.duration:.2f} s; wrote {args.out}" + (f" and {args.html}" if args.html else ""))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.demo import run_demo

    result = run_demo(args.out_dir, objects=args.objects, seed=args.seed)
    failed = [row for row in result["rows"] if row[-1] != "ok"]
    if failed:
        print(f"drake-pickplace demo: {len(failed)} plan(s) failed", file=sys.stderr)
        return 1
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.benchmark import BenchmarkConfig, run_benchmark

    for robot in args.robots:
        get_robot(robot)
    config = BenchmarkConfig(robots=args.robots, pairs=args.pairs, layouts=args.layouts,
                             sizes=args.sizes, sequencers=args.sequencers,
                             executors=args.executors, boxes=args.boxes, seed=args.seed,
                             exact_max_objects=args.exact_max_objects,
                             sweep_lookahead=args.sweep_lookahead, workers=args.workers,
                             engine=args.engine, scheduler=args.scheduler)
    run_benchmark(config, args.out_dir)  # an engine that cannot run fails before any work
    return 0


def _cmd_arrival_benchmark(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.arrival_benchmark import ArrivalConfig, run_arrival_benchmark

    config = ArrivalConfig(robots=args.robots, layouts=args.layouts, objects=args.objects,
                           box=args.box, seed=args.seed, workers=args.workers,
                           executor=args.executor)
    summary = run_arrival_benchmark(config, args.out_dir)
    return 1 if any(row[4] for row in summary) else 0  # column 4: the executor's failed plans


def _cmd_figures(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.figures import make_figures

    for path in args.runs:
        if not os.path.isfile(path):
            raise FileNotFoundError(f"--runs: no file {path!r} (a runs_*.csv of `benchmark`)")
    for png in make_figures(args.robot, args.out_dir, args.runs, args.objects, args.seed):
        print(f"wrote {png} (+ .csv)")
    return 0


def _cmd_value_ik_figure(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.value_ik_figure import value_ik_figure

    png = value_ik_figure(args.robot, args.out_dir, objects=args.objects, seed=args.seed,
                          box=args.box, sequencer=args.sequencer)
    print(f"wrote {png} (+ .csv)")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from drake_pickplace.reports.reproduce import stages

    return run_stages(main, stages(args.robots, args.quick),
                      results_folder(args.out_dir, args.quick), args.quick)


def _add_executor_options(p) -> None:
    from drake_pickplace.execution.legs import ExecutorSettings

    p.add_argument("--tolerance", type=positive_float, default=1e-3,
                   help="distance to each target that counts as reached (m)")
    p.add_argument("--max-steps", type=positive_int, default=3000,
                   help="step budget per leg of the reactive executors")
    p.add_argument("--keep-pointing-down", action="store_true",
                   help="metric-ik: keep the flange z axis pointing down (a soft cost)")
    p.add_argument("--w-rel-sweep", type=positive_float, nargs="+",
                   default=list(ExecutorSettings.w_rel_sweep), metavar="W_REL",
                   help="metric-ik-sweep: the gains w_rel rolled out on every leg (the best leg "
                        "is kept, see --sweep-lookahead)")
    _add_sweep_lookahead_option(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the IK starts")


def _add_sweep_lookahead_option(p) -> None:
    from drake_pickplace.execution.legs import ExecutorSettings

    p.add_argument("--sweep-lookahead", action=argparse.BooleanOptionalAction,
                   default=ExecutorSettings.sweep_lookahead,
                   help="metric-ik-sweep: score each leg with the method's next leg from its end")


def build_parser() -> argparse.ArgumentParser:
    from drake_base.parallel import ENGINES
    from drake_base.robots import known_robots
    from drake_pickplace.execution.executors import EXECUTORS, METRIC_EXECUTORS
    from drake_pickplace.execution.planning import SEQUENCERS
    from drake_pickplace.ik.solvers import SOLVERS
    from drake_pickplace.learning.networks import DISPLACEMENTS, FEATURES
    from drake_pickplace.learning.training import LOSSES, LR_SCHEDULES
    from drake_pickplace.learning.value_functions import COSTS, NETWORKS
    from drake_pickplace.tasks import BOXES

    robots, boxes = known_robots(), list(BOXES)
    parser = argparse.ArgumentParser(prog="drake-pickplace", description=__doc__)
    sub = parser.add_subparsers(title="subcommands", metavar="COMMAND")

    def robot_option(p, many: bool = False) -> None:
        if many:
            p.add_argument("--robots", nargs="+", choices=robots, default=robots,
                           help="robots from models/robots.yaml")
        else:
            p.add_argument("--robot", required=True, choices=robots,
                           help="a robot from models/robots.yaml")

    def out_dir_option(p, default: str) -> None:
        p.add_argument("--out-dir", default=default, help="folder for the tables and figures")

    def engine_options(p) -> None:
        """``--engine`` and ``--scheduler``: where the jobs run (drake_base.parallel.run_jobs)."""
        p.add_argument("--engine", default="local", choices=ENGINES,
                       help="local process pool or a dask.distributed cluster")
        p.add_argument("--scheduler", default=None,
                       help="dask scheduler address (default: $DASK_SCHEDULER_ADDRESS or a local "
                            "cluster)")

    p = add_subcommand(sub, "robots", "print each robot's joints and limits")
    p.add_argument("--robot", choices=robots, help="only this robot (default: all)")
    p.set_defaults(func=_cmd_robots)

    p = add_subcommand(sub, "dataset", "ground-truth arc lengths between end-effector positions")
    robot_option(p)
    p.add_argument("--pairs", type=positive_int, required=True,
                   help="number of start-goal pairs to solve")
    p.add_argument("--out", required=True, help="the .npz file to write")
    p.add_argument("--box", default="seed", choices=boxes,
                   help="task-space box the end points are drawn from")
    p.add_argument("--starts", type=positive_int, default=4, help="solver starts per pair")
    p.add_argument("--ik-seeds", type=positive_int, default=128,
                   help="random IK seeds per end point that the starts are drawn from")
    p.add_argument("--solver", default="snopt", choices=SOLVERS, help="nonlinear solver")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all cores)")
    engine_options(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled points and starts")
    p.add_argument("--chunk-size", type=positive_int, default=50,
                   help="pairs per resumable unit of work")
    p.set_defaults(func=_cmd_dataset)

    p = add_subcommand(sub, "cost-to-go-dataset",
                       "ground-truth V(q, x) = min ||q - q'|| s.t. FK(q') = x, and q*")
    robot_option(p)
    p.add_argument("--samples", type=positive_int, required=True,
                   help="number of (configuration, target) samples")
    p.add_argument("--out", required=True, help="the .npz file to write")
    p.add_argument("--box", default="seed", choices=boxes,
                   help="task-space box the targets are drawn from")
    p.add_argument("--configurations-per-target", type=positive_int, default=16,
                   help="configurations paired with each target")
    p.add_argument("--ik-starts", type=positive_int, default=24,
                   help="IK starts per target whose solutions are the candidates")
    p.add_argument("--refine-starts", type=positive_int, default=2,
                   help="nearest candidates each sample's program starts from")
    p.add_argument("--chunk-size", type=positive_int, default=256,
                   help="samples per resumable unit of work")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all cores)")
    engine_options(p)
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the targets, configurations and IK starts")
    p.set_defaults(func=_cmd_cost_to_go_dataset)

    p = add_subcommand(sub, "dataset-benchmark",
                       "throughput, success rate, starts-vs-value and eq. 4.1 agreement")
    robot_option(p, many=True)
    p.add_argument("--pairs", type=positive_int, default=200, help="pairs per robot")
    p.add_argument("--starts", type=positive_int, nargs="+", default=[1, 4, 16, 64],
                   help="solver starts per pair to compare")
    p.add_argument("--trajectory-pairs", type=positive_int, default=20,
                   help="pairs also solved with the full trajectory optimisation (eq. 4.1)")
    p.add_argument("--seed", type=int, default=1, help="seed of the sampled pairs")
    out_dir_option(p, "out/dataset_benchmark")
    p.set_defaults(func=_cmd_dataset_benchmark)

    p = add_subcommand(sub, "train", "train a value network on a ground-truth dataset")
    robot_option(p)
    p.add_argument("--data", required=True, nargs="+",
                   help="dataset .npz file(s) from `dataset` (several are concatenated)")
    p.add_argument("--model", choices=NETWORKS, required=True, help="network kind")
    p.add_argument("--out", required=True, help="checkpoint (.pt) to write")
    p.add_argument("--epochs", type=positive_int, default=5000, help="at most this many epochs")
    p.add_argument("--patience", type=positive_int, default=150,
                   help="stop after this many epochs without validation improvement")
    p.add_argument("--no-early-stopping", action="store_true",
                   help="train all --epochs (the method's 5000)")
    p.add_argument("--diagonal", choices=["softplus", "relu"], default="softplus",
                   help="DeLaN diagonal activation (relu as in the method)")
    p.add_argument("--features", choices=list(FEATURES), default="xyz",
                   help="per-point inputs: xyz (the method) or polar (xyz plus the distance "
                        "from and cos/sin of the angle around the base) (default: xyz)")
    p.add_argument("--symmetric", action="store_true",
                   help="build v(a, b) = v(b, a) into the network (default: off, as the method)")
    p.add_argument("--displacement", choices=list(DISPLACEMENTS), default="xyz",
                   help="DeLaN: the displacement its quadratic form acts on: xyz, x_i - x_j (the "
                        "method), or cylindrical, (angle around the base, distance from it, "
                        "height) differences (default: xyz)")
    p.add_argument("--hidden", type=positive_int, default=64,
                   help="width of both hidden layers (default: 64, as the method)")
    p.add_argument("--learning-rate", type=positive_float, default=1e-4,
                   help="Adam learning rate (default: 1e-4, as the method)")
    p.add_argument("--lr-schedule", choices=list(LR_SCHEDULES), default="constant",
                   help="constant, or cosine annealing to zero over --epochs (default: constant)")
    p.add_argument("--loss", choices=list(LOSSES), default="mse",
                   help="mse: squared error in rad^2 (the method); relative: squared relative "
                        "error (default: mse)")
    p.add_argument("--batch-size", type=positive_int, default=256,
                   help="pairs per Adam step (default: 256, as the method)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="torch CPU threads (default: torch's, one per core); use 1 when other "
                        "jobs share the cores: two trainings of torch's default on two cores "
                        "ran 30 times slower here than with one thread each")
    p.add_argument("--seed", type=int, default=0, help="seed of the weights and batches")
    p.set_defaults(func=_cmd_train)

    p = add_subcommand(sub, "train-cost-to-go",
                       "train the V(q, x) and q*(q, x) network on a cost-to-go dataset")
    robot_option(p)
    p.add_argument("--data", required=True, help="dataset .npz from `cost-to-go-dataset`")
    p.add_argument("--heldout", default=None,
                   help="independent dataset .npz to report errors on (default: none)")
    p.add_argument("--out", required=True, help="checkpoint (.pt) to write")
    p.add_argument("--epochs", type=positive_int, default=300, help="at most this many epochs")
    p.add_argument("--patience", type=positive_int, default=100,
                   help="stop after this many epochs without validation improvement")
    p.add_argument("--hidden", type=positive_int, default=128, help="width of the hidden layers")
    p.add_argument("--layers", type=positive_int, default=3, help="number of hidden layers")
    p.add_argument("--learning-rate", type=positive_float, default=1e-3,
                   help="Adam learning rate, cosine-annealed to zero over --epochs")
    p.add_argument("--batch-size", type=positive_int, default=512, help="samples per Adam step")
    p.add_argument("--threads", type=positive_int, default=1,
                   help="torch threads (one is fastest for this small network on a busy machine)")
    p.add_argument("--seed", type=int, default=0, help="seed of the weights and batches")
    p.set_defaults(func=_cmd_train_cost_to_go)

    p = add_subcommand(sub, "value", "evaluate an arc-length cost on query pairs")
    robot_option(p)
    p.add_argument("--model", choices=COSTS, required=True, help="edge cost kind")
    p.add_argument("--query", required=True, help=".npz with x_start (N,3), x_goal (N,3) in m")
    p.add_argument("--out", required=True, help=".npz to write (the query plus value, rad)")
    p.add_argument("--checkpoint", default=None,
                   help="network checkpoint (default: the model shipped in models/)")
    p.set_defaults(func=_cmd_value)

    p = add_subcommand(sub, "value-benchmark",
                       "Table 4.4, cost-matrix inference time and the gradient-flow figure")
    robot_option(p, many=True)
    p.add_argument("--objects", type=positive_int, default=50,
                   help="objects of the timed cost matrix (2 x objects + 1 points)")
    p.add_argument("--threads", type=positive_int, default=1,
                   help="torch CPU threads while timing (default: 1)")
    out_dir_option(p, "out/value_benchmark")
    p.set_defaults(func=_cmd_value_benchmark)

    p = add_subcommand(sub, "sequence", "pick-and-place order by capacity-1 vehicle routing")
    robot_option(p)
    p.add_argument("--objects", required=True, help="objects YAML file")
    p.add_argument("--cost", choices=COSTS, default="delan", help="edge cost")
    p.add_argument("--time-limit", type=positive_float, default=None,
                   help="backstop on the OR-Tools search above 12 objects (s; default: "
                        "max(2, 0.1 x objects)); the search ends at its solution limit first, "
                        "the JSON's 'termination' says what ended it")
    p.add_argument("--out", required=True, help="JSON file to write")
    p.set_defaults(func=_cmd_sequence)

    p = add_subcommand(sub, "sequence-benchmark", "Table 4.3: cost-matrix and routing time")
    robot_option(p, many=True)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[4, 6, 10, 20, 50],
                   help="numbers of objects")
    p.add_argument("--cost", choices=[c for c in COSTS if c != "exact"], default="delan",
                   help="edge cost")
    p.add_argument("--seed", type=int, default=0, help="seed of the layouts")
    out_dir_option(p, "out/sequence_benchmark")
    p.set_defaults(func=_cmd_sequence_benchmark)

    p = add_subcommand(sub, "plan", "sequence and execute a layout; a retimed joint trajectory")
    robot_option(p)
    p.add_argument("--objects", required=True, help="objects YAML file")
    p.add_argument("--sequencer", choices=SEQUENCERS, default="delan",
                   help="edge cost of the routing, or value (the cost-to-go rolled along the "
                        "chain)")
    p.add_argument("--executor", choices=EXECUTORS, default="metric-ik",
                   help="how each leg is executed")
    p.add_argument("--out", required=True, help="PLAN.npz to write")
    p.add_argument("--html", default=None, help="also write a Meshcat replay (StaticHtml)")
    _add_executor_options(p)
    p.set_defaults(func=_cmd_plan)

    p = add_subcommand(sub, "demo", "10-object Panda task: tables and a replay (the main demo)")
    p.add_argument("--objects", type=positive_int, default=10, help="objects in the layout")
    p.add_argument("--seed", type=int, default=0, help="seed of the layout")
    out_dir_option(p, "out/demo")
    p.set_defaults(func=_cmd_demo)

    p = add_subcommand(sub, "figures", "Figs. 4.4 and 4.8 (and 4.7 from benchmark runs)")
    robot_option(p)
    p.add_argument("--runs", nargs="*", default=[],
                   help="runs_*.csv files of `benchmark` for Fig. 4.7 (default: none)")
    p.add_argument("--objects", type=positive_int, default=10,
                   help="objects of the Fig. 4.8 layout")
    p.add_argument("--seed", type=int, default=0, help="seed of the pair and the layout")
    out_dir_option(p, "out/figures")
    p.set_defaults(func=_cmd_figures)

    p = add_subcommand(sub, "value-ik-figure",
                       "one task executed by metric-ik and by value-ik: joint paths side by side")
    robot_option(p)
    p.add_argument("--objects", type=positive_int, default=6, help="objects in the layout")
    p.add_argument("--box", choices=boxes, default="seed", help="task-space box of the layout")
    p.add_argument("--sequencer", choices=SEQUENCERS, default="delan",
                   help="the order both executors follow")
    p.add_argument("--seed", type=int, default=0, help="seed of the layout, as in `benchmark`")
    out_dir_option(p, "out/figures")
    p.set_defaults(func=_cmd_value_ik_figure)

    p = add_subcommand(sub, "reproduce",
                       "every pick-and-place table and figure, stage by stage (resumes)")
    robot_option(p, many=True)
    add_reproduce_arguments(p, "small sizes for a first look in minutes")
    p.set_defaults(func=_cmd_reproduce)

    p = add_subcommand(sub, "benchmark", "Tables 4.1, 4.2 and Figs. 4.5/4.6 for every robot")
    p.description += (
        ". Resumes: each finished job (one layout's rows: robot, box, size, layout index; or one "
        "start-goal pair's) is kept in OUT_DIR/benchmark.parts/ with the run's settings, and a "
        "rerun with the same settings (--workers, --engine and --scheduler may differ) skips the "
        "finished jobs and writes the same tables. A rerun into the same --out-dir with other "
        "settings is refused with an error naming the folder and the settings that differ: "
        "delete the folder or choose another --out-dir. The folder is removed once every table "
        "is written.")
    robot_option(p, many=True)
    p.add_argument("--pairs", type=int, default=1000,
                   help="start-goal pairs for Figs. 4.5/4.6 (0: none)")
    p.add_argument("--layouts", type=positive_int, default=10, help="layouts per size and box")
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[4, 6, 10, 20, 50],
                   help="numbers of objects")
    p.add_argument("--sequencers", nargs="+", choices=SEQUENCERS, default=list(COSTS),
                   help="edge costs of the routing, or value (the cost-to-go rolled along the "
                        "chain)")
    p.add_argument("--executors", nargs="+", choices=EXECUTORS, default=list(EXECUTORS),
                   help="executors to compare")
    p.add_argument("--boxes", nargs="+", choices=boxes, default=boxes,
                   help="task-space boxes of the layouts")
    p.add_argument("--exact-max-objects", type=positive_int, default=10,
                   help="the exact sequencer only up to this many objects (it is slow)")
    _add_sweep_lookahead_option(p)
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all cores)")
    engine_options(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the layouts and pairs")
    out_dir_option(p, "out/benchmark")
    p.set_defaults(func=_cmd_benchmark)

    p = add_subcommand(sub, "arrival-benchmark",
                       "metric IK's failed legs, stall recoveries and arc length vs the oracle "
                       "over random layouts (exit 1 if a plan fails)")
    robot_option(p, many=True)
    p.add_argument("--layouts", type=positive_int, default=100,
                   help="random layouts per robot")
    p.add_argument("--objects", type=positive_int, default=10,
                   help="objects per layout")
    p.add_argument("--box", choices=boxes, default="seed",
                   help="task-space box of the layouts")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all cores)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the layouts, as in `benchmark`")
    p.add_argument("--executor", choices=METRIC_EXECUTORS, default="metric-ik",
                   help="the executor measured (the method, or metric-ik-sweep)")
    out_dir_option(p, "out/arrival_benchmark")
    p.set_defaults(func=_cmd_arrival_benchmark)
    return parser


def main(argv=None) -> int:
    return run_main(build_parser(), argv)
