"""Both command lines: every option of every subcommand explains itself, known sets are choices."""

import argparse

import pytest

#: Options whose values come from a known set.
KNOWN_SETS = {"--robot", "--robots", "--box", "--boxes", "--solver", "--engine", "--model",
              "--cost", "--sequencer", "--sequencers", "--executor", "--executors",
              "--controller", "--controllers", "--depth"}


def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.items()


@pytest.mark.parametrize("module", ["drake_pickplace.cli", "drake_rtvs.cli"])
def test_every_option_has_help_and_known_sets_are_choices(module):
    import importlib

    parser = importlib.import_module(module).build_parser()
    missing, free = [], []
    for name, sub in _subcommands(parser):
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flag = action.option_strings[0]
            if not action.help:
                missing.append(f"{name} {flag}")
            if flag in KNOWN_SETS and not action.choices:
                free.append(f"{name} {flag}")
        sub.format_help()  # every help line renders (the formatter fills in the defaults)
    assert not missing, f"options without help: {missing}"
    assert not free, f"options that take a known set as a free string: {free}"


def test_robot_choices_come_from_the_registry():
    from drake_base.robots import known_robots
    from drake_pickplace.cli import build_parser

    parser = build_parser()
    choices = dict(_subcommands(parser))["dataset"]._option_string_actions["--robot"].choices
    assert list(choices) == known_robots()
    with pytest.raises(SystemExit) as stop:
        parser.parse_args(["dataset", "--robot", "kuka", "--pairs", "1", "--out", "x.npz"])
    assert stop.value.code == 2


def test_progress_to_a_log_is_a_few_lines(tmp_path):
    """A bar written to a file redraws every few seconds at most, not once per step."""
    from drake_base.progress import LOG_INTERVAL_S, progress_bar

    with open(tmp_path / "log.txt", "w") as log:
        bar = progress_bar(total=2000, file=log, desc="steps")
        for _ in range(2000):
            bar.set_postfix(error="1", refresh=False)
            bar.update(1)
        bar.close()
    lines = (tmp_path / "log.txt").read_text().replace("\r", "\n").strip().splitlines()
    assert bar.mininterval == LOG_INTERVAL_S
    assert len(lines) <= 3, lines


def test_train_threads_sets_torch_threads_and_writes_a_checkpoint(tmp_path):
    """`train --threads 1` trains with one torch thread (here one epoch on a shipped file)."""
    import torch

    from drake_base.packages import MODELS_DIR
    from drake_pickplace.cli import main
    from drake_pickplace.learning.checkpoints import load_checkpoint

    before = torch.get_num_threads()
    out = tmp_path / "mlp.pt"
    try:
        torch.set_num_threads(2)
        assert main(["train", "--robot", "ur5e", "--data",
                     str(MODELS_DIR / "datasets" / "ur5e_seed_box_s1.npz"), "--model", "mlp",
                     "--epochs", "1", "--threads", "1", "--out", str(out)]) == 0
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    _, meta = load_checkpoint(out, "ur5e", "mlp")
    assert meta["metrics"]["epochs"] == 1
    # the command recorded is the one given to main(), not the caller's (pytest's) command line
    assert meta["training"]["command"].startswith("drake-pickplace train --robot ur5e")


def _parse(argv):
    from drake_pickplace.cli import build_parser

    return build_parser().parse_args(argv)


@pytest.mark.parametrize("argv,config_type", [
    (["dataset", "--robot", "panda", "--pairs", "3", "--out", "x.npz"],
     "drake_pickplace.ground_truth.dataset:DatasetConfig"),
    (["train", "--robot", "panda", "--data", "d.npz", "--model", "delan", "--out", "m.pt"],
     "drake_pickplace.learning.training:TrainConfig"),
    (["train-cost-to-go", "--robot", "panda", "--data", "d.npz", "--out", "m.pt"],
     "drake_pickplace.learning.cost_to_go:CostToGoTrainConfig"),
    (["plan", "--robot", "panda", "--objects", "o.yaml", "--out", "p.npz"],
     "drake_pickplace.execution.legs:ExecutorSettings"),
    (["benchmark"], "drake_pickplace.reports.benchmark:BenchmarkConfig"),
    (["arrival-benchmark"], "drake_pickplace.reports.arrival_benchmark:ArrivalConfig"),
])
def test_flags_default_to_the_dataclass(argv, config_type):
    """Each setting is defined once: a command line without the optional flags gives the
    dataclass's own defaults, and every option field is a flag."""
    import dataclasses
    import importlib

    from drake_base.cli_options import cli_fields, from_args

    module, name = config_type.split(":")
    cls = getattr(importlib.import_module(module), name)
    required = {"robot": "panda", "pairs": 3}
    given = {f.name: required[f.name] for f in dataclasses.fields(cls)
             if f.name in required and f"--{f.name}" in argv}
    assert all(f.name in given for f in dataclasses.fields(cls)
               if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)
    expected = cls(**given)
    assert from_args(cls, _parse(argv)) == expected
    parser = dict(_subcommands(importlib.import_module("drake_pickplace.cli").build_parser()))
    flags = parser[argv[0]]._option_string_actions
    assert all((f.metadata.get("flag") or "--" + f.name.replace("_", "-")) in flags
               for f, _ in cli_fields(cls))


def test_config_file_with_flags_as_overrides(tmp_path):
    from drake_base.cli_options import from_args
    from drake_pickplace.execution.legs import ExecutorSettings
    from drake_pickplace.ground_truth.dataset import DatasetConfig

    path = tmp_path / "dataset.yaml"
    path.write_text("starts: 8\nseed: 3\nbox: tabletop\n")
    args = _parse(["dataset", "--robot", "ur5e", "--pairs", "2", "--out", "x.npz", "--config",
                   str(path), "--seed", "5"])
    assert from_args(DatasetConfig, args) == DatasetConfig("ur5e", 2, box="tabletop", starts=8,
                                                           seed=5)
    base = ["plan", "--robot", "panda", "--objects", "o.yaml", "--out", "p.npz"]
    settings = from_args(ExecutorSettings, _parse([*base, "--w-rel-sweep", "1", "2",
                                                   "--no-sweep-lookahead"]))
    assert settings.w_rel_sweep == (1.0, 2.0) and settings.sweep_lookahead is False
    for text, message in (("stars: 8\n", "unknown key 'stars'"),
                          ("starts: eight\n", "starts: expected int"),
                          ("box: attic\n", "not one of"), ("- 1\n", "mapping")):
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            from_args(DatasetConfig, _parse(["dataset", "--robot", "ur5e", "--pairs", "2",
                                             "--out", "x.npz", "--config", str(path)]))
