"""An arm the project does not ship, from a robots file and a models folder outside the package:
the registry, the network lookup, and the whole path through the commands (fit-robot, layout,
plan, an eye-in-hand servo replay)."""

import json
import math

import numpy as np
import pytest

from drake_base.dh_urdf import DhLink, dh_to_urdf

#: A small 4-joint arm (standard DH): a base yaw, three pitch joints.
ARM_DH = (DhLink(0.3, 0.0, math.pi / 2, -2.8, 2.8, 2.0, 6.0, 2.0),
          DhLink(0.0, 0.35, 0.0, -2.0, 2.0, 2.0, 6.0, 1.5),
          DhLink(0.0, 0.3, 0.0, -2.6, 2.6, 2.0, 6.0, 1.0),
          DhLink(0.0, 0.1, 0.0, -2.6, 2.6, 2.5, 8.0, 0.5))
ROBOTS_YAML = """robots:
  - name: arm4
    model_url: urdf/arm4.urdf
    base_frame: base_link
    end_effector_frame: tool0
    nominal_q: [0.0, 1.2, -1.6, -1.1]
"""


@pytest.fixture()
def arm_files(tmp_path, monkeypatch):
    """The arm's URDF (with unnamed geometry, as dh_urdf writes it) and a robots file naming it
    by a relative path; the environment variables the commands set are restored afterwards."""
    (tmp_path / "urdf").mkdir()
    (tmp_path / "urdf" / "arm4.urdf").write_text(dh_to_urdf("arm4", ARM_DH))
    robots = tmp_path / "robots.yaml"
    robots.write_text(ROBOTS_YAML)
    for name in ("DRAKE_PLANNING_ROBOTS", "DRAKE_PLANNING_MODELS_DIR",
                 "DRAKE_PLANNING_CHECKPOINTS"):
        monkeypatch.delenv(name, raising=False)
    return robots


def test_robots_file_joins_the_registry(arm_files, monkeypatch):
    from drake_base.robots import get_robot, known_robots, use_robots_file
    from drake_pickplace.tasks import get_box, reachable

    assert "arm4" not in known_robots()
    use_robots_file(arm_files)
    assert {"arm4", "panda", "ur5e"} <= set(known_robots())
    robot = get_robot("arm4")
    assert robot.config.model_url == str(arm_files.parent / "urdf" / "arm4.urdf")
    assert robot.num_positions == 4 and np.allclose(robot.acceleration_limit, [6, 6, 6, 8])
    box = get_box("robot", robot)  # no task_box: derived from the reach
    points = box.sample(200, np.random.default_rng(3))
    assert reachable(robot, points).mean() > 0.9
    assert get_box("robot", "panda").lower == (-0.8, -0.3, 0.2)  # the registry's task_box


def test_robots_file_errors_name_the_file(tmp_path, arm_files):
    from drake_base.robots import use_robots_file

    bad = tmp_path / "bad.yaml"
    bad.write_text(ROBOTS_YAML.replace("urdf/arm4.urdf", "urdf/missing.urdf"))
    with pytest.raises(ValueError, match="bad.yaml.*model_url.*missing.urdf.*does not exist"):
        use_robots_file(bad)
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        use_robots_file(tmp_path / "nowhere.yaml")
    twice = tmp_path / "twice.yaml"
    twice.write_text(ROBOTS_YAML.replace("arm4\n", "panda\n", 1).replace(
        "urdf/arm4.urdf", str(arm_files.parent / "urdf" / "arm4.urdf")))
    use_robots_file(twice)
    from drake_base.robots import known_robots

    with pytest.raises(ValueError, match="robot 'panda' is defined twice"):
        known_robots()


def test_unnamed_geometry_gets_names(arm_files):
    from drake_base.robots import urdf_with_geometry_names

    text = urdf_with_geometry_names(arm_files.parent / "urdf" / "arm4.urdf")
    assert 'name="link1_visual_0"' in text and 'name="link1_collision_0"' in text
    assert "drake:acceleration" in text


def test_a_missing_network_says_how_to_provide_it(arm_files):
    from drake_base.robots import use_robots_file
    from drake_pickplace.learning.checkpoints import require_network, robots_with_networks

    use_robots_file(arm_files)
    with pytest.raises(FileNotFoundError, match="no delan network for robot 'arm4'.*fit-robot"
                                                ".*DRAKE_PLANNING_MODELS_DIR.*--checkpoint"):
        require_network("arm4", "delan")
    assert "arm4" not in robots_with_networks() and "panda" in robots_with_networks()


def _main(module, argv) -> int:
    import importlib

    return importlib.import_module(f"{module}.cli").main([str(a) for a in argv])


@pytest.mark.slow
def test_new_arm_through_every_command(tmp_path, arm_files, capsys):
    """fit-robot (tiny sizes), layout, plan with metric-ik and value-ik, and an eye-in-hand
    scene written for the arm, servoed with a replay."""
    models = tmp_path / "models"
    sources = ["--robots-file", arm_files]
    fit = ["fit-robot", "--robot", "arm4", "--quick", "--pairs", 100, "--heldout-pairs", 30,
           "--samples", 256, "--heldout-samples", 128, "--epochs", 100, "--workers", 1,
           "--models-dir", models, *sources]
    assert _main("drake_pickplace", fit) == 0
    report = json.loads((models / "arm4_fit_report.json").read_text())
    for kind in ("delan", "mlp", "cost_to_go"):
        assert (models / f"arm4_{kind}.pt").is_file()
        assert np.isfinite(report["networks"][kind]["heldout"]["median_relative"])
    assert (models / "arm4_fit_report.md").is_file()
    capsys.readouterr()
    assert _main("drake_pickplace", fit) == 0
    assert capsys.readouterr().out.count("done already") == 7  # a rerun skips every stage

    layout = tmp_path / "layout.yaml"
    assert _main("drake_pickplace", ["layout", "--robot", "arm4", "--objects", 3, "--seed", 1,
                                     "--out", layout, *sources]) == 0
    for executor in ("metric-ik", "value-ik"):
        out = tmp_path / f"plan_{executor}.npz"
        code = _main("drake_pickplace", ["plan", "--robot", "arm4", "--objects", layout,
                                         "--executor", executor, "--out", out,
                                         "--models-dir", models, *sources])
        printed = capsys.readouterr()
        assert code == 0, printed.err
        assert "status: arrived" in printed.out
        with np.load(out) as f:
            assert json.loads(str(f["meta"]))["status"] == "arrived"

    scene = tmp_path / "scene" / "desk_arm4.yaml"
    assert _main("drake_rtvs", ["make-eye-in-hand-scene", "--robot", "arm4", "--look-at", 0.45,
                                0.0, 0.0, "--camera-xyz", 0, 0, 0, "--camera-rpy-deg", 0, 90, 0,
                                "--out", scene, *sources]) == 0
    assert (scene.parent / "textures" / "ihc.png").is_file()
    run, html = tmp_path / "run.npz", tmp_path / "run.html"
    code = _main("drake_rtvs", ["servo", "--scene", scene, "--max-steps", 10, "--out", run,
                                "--html", html, *sources])
    assert code in (0, 3)  # converged, or the step budget spent
    assert run.is_file() and "<html" in html.read_text()[:2000].lower()
    with np.load(run) as f:  # four joints cannot keep a 6-D twist's direction: steered, it moves
        assert np.max(np.abs(f["q"] - f["q"][0])) > 1e-3
