"""``drake-pickplace fit-robot``: every network a new arm needs, in one resumable command.

The stages, each a command of this CLI with the recipe of the shipped networks
(``models/value_functions/README.md``), run into ``MODELS_DIR/fit_ROBOT/`` (``fit_ROBOT_quick``
with ``--quick``) and resume like ``reproduce`` (a finished stage is skipped, an interrupted
dataset continues from its finished chunks):

1. ground truth: arc-length pairs from 32 starts in the robot's box, and an independent held-out
   set (seed 1000); cost-to-go samples and their held-out set (seed + 1);
2. the DeLaN and the MLP (polar inputs, built-in symmetry, the DeLaN on the cylindrical
   displacement, Adam at 3e-3 cosine-annealed over 300 epochs, one torch thread), and the
   cost-to-go network, written as ``MODELS_DIR/ROBOT_{delan,mlp,cost_to_go}.pt``, where every
   command finds them (``--models-dir``, ``$DRAKE_PLANNING_MODELS_DIR``);
3. the held-out errors, printed and saved as ``MODELS_DIR/ROBOT_fit_report.{json,md}``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from drake_base.atomic_io import save_json, save_text
from drake_base.cli_options import option
from drake_base.cli_support import positive_int
from drake_base.parallel import ENGINES
from drake_base.reproduce import Stage, run_stages
from drake_base.robots import known_robots
from drake_base.tables import to_markdown

#: The sizes of a full fit (the shipped networks' recipe) and of ``--quick``.
FULL_SIZES = {"pairs": 44000, "heldout_pairs": 1000, "samples": 20000, "heldout_samples": 4000,
              "epochs": 300}
QUICK_SIZES = {"pairs": 2000, "heldout_pairs": 250, "samples": 4096, "heldout_samples": 1024,
               "epochs": 300}
#: The value networks' training flags of the shipped recipe (the DeLaN adds its displacement).
RECIPE = ("--features", "polar", "--symmetric", "--learning-rate", "3e-3", "--lr-schedule",
          "cosine", "--threads", "1")
#: The seed of the held-out pairs (as the shipped ``ROBOT_seed_box_test.npz``).
HELDOUT_SEED = 1000


def _boxes():
    from drake_pickplace.tasks import BOXES

    return list(BOXES)


def _sizes_help(name: str, what: str) -> str:
    return f"{what} (default: {FULL_SIZES[name]}; --quick: {QUICK_SIZES[name]})"


@dataclass
class FitConfig:
    """What ``fit-robot`` makes and how (the command's flags)."""

    robot: str = option(help="a robot from models/robots.yaml or --robots-file",
                        choices=known_robots)
    quick: bool = option(False, help="small sizes for a first look (a 7-joint arm in under 10 "
                                     "minutes on two cores)")
    pairs: int | None = option(None, help=_sizes_help("pairs", "arc-length pairs to train on"),
                               type=positive_int)
    heldout_pairs: int | None = option(
        None, help=_sizes_help("heldout_pairs", "held-out arc-length pairs"), type=positive_int)
    samples: int | None = option(
        None, help=_sizes_help("samples", "cost-to-go samples to train on"), type=positive_int)
    heldout_samples: int | None = option(
        None, help=_sizes_help("heldout_samples", "held-out cost-to-go samples"),
        type=positive_int)
    epochs: int | None = option(None, help=_sizes_help("epochs", "at most this many epochs of "
                                                                 "each network"),
                                type=positive_int)
    starts: int = option(32, help="solver starts per arc-length pair (the shipped labels')",
                         type=positive_int)
    box: str = option("robot", help="task-space box of the ground truth (robot: the robot's own)",
                      choices=_boxes)
    seed: int = option(0, help="seed of the training data and the networks")
    workers: int | None = option(None, help="worker processes of the ground truth (default: all "
                                            "cores)", type=positive_int)
    engine: str = option("local", help="local process pool or a dask.distributed cluster",
                         choices=ENGINES)
    scheduler: str | None = option(None, help="dask scheduler address (default: "
                                              "$DASK_SCHEDULER_ADDRESS or a local cluster)")

    def size(self, name: str) -> int:
        """A size: the flag's, else the mode's default."""
        value = getattr(self, name)
        return value if value is not None else (QUICK_SIZES if self.quick else FULL_SIZES)[name]


def fit_folder(models_dir: Path, config: FitConfig) -> Path:
    """The folder of the stages' datasets and markers."""
    return Path(models_dir) / f"fit_{config.robot}{'_quick' if config.quick else ''}"


def network_path(models_dir: Path, robot: str, kind: str) -> Path:
    from drake_pickplace.learning.checkpoints import network_file_name

    return Path(models_dir) / network_file_name(robot, kind)


def stages(config: FitConfig, models_dir: Path) -> list[Stage]:
    """The stages in order (datasets into their folders, networks into ``models_dir``)."""
    r, box, seed = config.robot, config.box, str(config.seed)
    run = ["--engine", config.engine]
    if config.workers is not None:
        run += ["--workers", str(config.workers)]
    if config.scheduler:
        run += ["--scheduler", config.scheduler]
    run_argv = tuple(run)
    pairs = {"pairs": f"{{root}}/pairs/{r}_pairs.npz",
             "heldout": f"{{root}}/pairs_heldout/{r}_pairs_heldout.npz"}
    samples = {"samples": f"{{root}}/cost_to_go/{r}_cost_to_go.npz",
               "heldout": f"{{root}}/cost_to_go_heldout/{r}_cost_to_go_heldout.npz"}
    dataset = ("dataset", "--robot", r, "--box", box, "--starts", str(config.starts))
    ctg = ("cost-to-go-dataset", "--robot", r, "--box", box)
    epochs = ("--epochs", str(config.size("epochs")))
    train = ("train", "--robot", r, "--data", pairs["pairs"], *RECIPE, *epochs, "--seed", seed)
    out = [
        Stage("pairs", (*dataset, "--pairs", str(config.size("pairs")), "--seed", seed,
                        "--out", pairs["pairs"]), "ground truth: arc-length pairs", run_argv),
        Stage("pairs_heldout", (*dataset, "--pairs", str(config.size("heldout_pairs")),
                                "--seed", str(HELDOUT_SEED), "--out", pairs["heldout"]),
              "ground truth: held-out arc-length pairs", run_argv),
        Stage("cost_to_go", (*ctg, "--samples", str(config.size("samples")), "--seed", seed,
                             "--out", samples["samples"]), "ground truth: cost-to-go samples",
              run_argv),
        Stage("cost_to_go_heldout", (*ctg, "--samples", str(config.size("heldout_samples")),
                                     "--seed", str(config.seed + 1), "--out",
                                     samples["heldout"]),
              "ground truth: held-out cost-to-go samples", run_argv),
        Stage("train_delan", (*train, "--model", "delan", "--displacement", "cylindrical",
                              "--out", str(network_path(models_dir, r, "delan"))),
              "the DeLaN"),
        Stage("train_mlp", (*train, "--model", "mlp",
                            "--out", str(network_path(models_dir, r, "mlp"))), "the MLP"),
        Stage("train_cost_to_go", ("train-cost-to-go", "--robot", r, "--data",
                                   samples["samples"], "--heldout", samples["heldout"], *epochs,
                                   "--seed", seed,
                                   "--out", str(network_path(models_dir, r, "cost_to_go"))),
              "the cost-to-go network"),
    ]
    return out


def heldout_report(config: FitConfig, models_dir: Path) -> dict:
    """The networks' errors on the held-out sets (and on their training data's split)."""
    from drake_pickplace.learning.checkpoints import load_checkpoint, read_payload
    from drake_pickplace.learning.cost_to_go import FORMAT as COST_TO_GO_FORMAT
    from drake_pickplace.reports.value_report import evaluate_heldout

    folder = fit_folder(models_dir, config)
    heldout = folder / "pairs_heldout" / f"{config.robot}_pairs_heldout.npz"
    report = {"robot": config.robot, "settings": asdict(config),
              "sizes": {name: config.size(name) for name in FULL_SIZES}, "networks": {}}
    for kind in ("delan", "mlp"):
        path = network_path(models_dir, config.robot, kind)
        _, meta = load_checkpoint(path, config.robot, kind)
        metrics = meta["metrics"]
        report["networks"][kind] = {
            "file": str(path), "epochs": metrics["epochs"],
            "train": metrics["train"], "test": metrics["test"],
            "heldout": evaluate_heldout(config.robot, kind, path, heldout)}
    path = network_path(models_dir, config.robot, "cost_to_go")
    metrics = read_payload(path, COST_TO_GO_FORMAT, config.robot)["metrics"]
    report["networks"]["cost_to_go"] = {"file": str(path), "epochs": metrics["epochs"],
                                        "train": metrics["train"],
                                        "heldout": metrics["heldout"]}
    return report


def report_markdown(report: dict) -> str:
    """The report as a Markdown table (relative errors in %)."""
    rows = []
    for kind, entry in report["networks"].items():
        h = entry["heldout"]
        rows.append([kind, entry["epochs"], f"{100 * entry['train']['median_relative']:.2f}%",
                     f"{100 * h['median_relative']:.2f}%", f"{100 * h['p90_relative']:.2f}%",
                     f"{h.get('mse', float('nan')):.5f}" if "mse" in h else "",
                     f"{h['mae']:.4f}"])
    sizes = ", ".join(f"{k} {v}" for k, v in report["sizes"].items())
    return (f"# {report['robot']}: networks of `drake-pickplace fit-robot`"
            f"{' --quick' if report['settings']['quick'] else ''}\n\n"
            f"Sizes: {sizes}; box {report['settings']['box']}, seed {report['settings']['seed']}."
            " Relative errors of the arc length (DeLaN, MLP) and of V (cost-to-go) on the "
            "held-out sets (drawn with their own seeds).\n\n"
            + to_markdown(["network", "epochs", "train median", "held-out median",
                           "held-out p90", "held-out MSE (rad^2)", "held-out MAE (rad)"], rows))


def fit_robot(config: FitConfig, models_dir: Path, main: Callable[[list[str]], int],
              log=print) -> int:
    """Runs the unfinished stages, then writes and prints the held-out report; the first
    failing stage's exit code, or 0."""
    models_dir = Path(models_dir)
    code = run_stages(main, stages(config, models_dir), fit_folder(models_dir, config),
                      quick=False, log=log)
    if code != 0:
        return code
    report = heldout_report(config, models_dir)
    base = models_dir / f"{config.robot}_fit_report"
    save_json(base.with_suffix(".json"), report)
    text = report_markdown(report)
    save_text(base.with_suffix(".md"), text)
    log(text)
    log(f"wrote {base}.json and .md; use the networks with --models-dir {models_dir} "
        f"(or DRAKE_PLANNING_MODELS_DIR={models_dir})")
    return 0
