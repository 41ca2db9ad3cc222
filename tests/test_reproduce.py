"""The reproduce commands' stage runner: skips finished stages, resumes at the first unfinished
one, marks quick outputs; and the stage lists name only real subcommands and options."""

import pytest

from drake_base.reproduce import QUICK_PREFIX, Stage, run_stages


def test_stages_resume_and_mark_quick(tmp_path):
    calls = []

    def main(argv):
        calls.append(argv)
        folder = argv[-1]
        if "fail" in argv and len(calls) == 2:
            return 1  # interrupted the first time
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        (tmp_path / folder / "table.csv").write_text("a\n1\n")
        return 0

    stages = [Stage("one", ("make", "{out}"), "first"),
              Stage("two", ("make", "fail", "{out}"), "second")]
    assert run_stages(main, stages, tmp_path, quick=True, log=lambda *_: None) == 1
    assert (tmp_path / "one" / f"{QUICK_PREFIX}table.csv").exists()
    assert run_stages(main, stages, tmp_path, quick=True, log=lambda *_: None) == 0
    assert [c[0] for c in calls] == ["make", "make", "make"]  # stage one ran once
    assert (tmp_path / "two" / f"{QUICK_PREFIX}table.csv").exists()
    # Other settings (a full run) redo a stage.
    assert run_stages(main, stages[:1], tmp_path, quick=False, log=lambda *_: None) == 0
    assert len(calls) == 4


@pytest.mark.parametrize("package", ["drake_pickplace", "drake_rtvs"])
@pytest.mark.parametrize("quick", [True, False])
def test_stage_arguments_parse(package, quick):
    import importlib

    cli = importlib.import_module(f"{package}.cli")
    reproduce = importlib.import_module(f"{package}.reports.reproduce")
    stages = (reproduce.stages(["panda", "ur5e"], quick) if package == "drake_pickplace"
              else reproduce.stages(quick))
    parser = cli.build_parser()
    for stage in stages:
        argv = [a.replace("{out}", "x").replace("{root}", "r").replace("{quick}", "")
                for a in stage.argv]
        args = parser.parse_args(argv)  # exits 2 on an unknown option or value
        assert hasattr(args, "func"), stage
