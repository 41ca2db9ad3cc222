import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from drake_base.paths import linear_path
from drake_pickplace.ground_truth.arc_length import ArcLengthSolver
from drake_pickplace.ground_truth.dataset import DatasetConfig, DatasetWriter, load_dataset
from drake_pickplace.ik.joint_space import nearest_equivalent
from drake_pickplace.tasks import SEED_BOX


@pytest.fixture(scope="module")
def panda_pairs(panda):
    rng = np.random.default_rng(3)
    solver = ArcLengthSolver(panda, starts=4, seed=3)
    pairs = []
    while len(pairs) < 3:
        a, b = SEED_BOX.sample(2, rng)
        result = solver.solve_pair(a, b)
        if result.success:
            pairs.append((a, b, result))
    return solver, pairs


def test_pair_program_agrees_with_trajectory_optimisation(panda_pairs):
    solver, pairs = panda_pairs
    for a, b, _ in pairs:
        seeds, _ = solver.seed_pairs(a, b)
        pair = solver.solve_pair_from(a, b, seeds)
        trajectories = [solver.solve_trajectory(a, b, linear_path(qa, qb, 8)) for qa, qb in seeds]
        best = min(arc for _, arc, ok in trajectories if ok)
        assert best == pytest.approx(pair.arc_length, abs=1e-6)


def test_trajectory_velocity_bounds_bind_when_dt_is_small(panda_pairs):
    solver, pairs = panda_pairs
    a, b, pair = pairs[0]
    knots = linear_path(pair.q_start, pair.q_goal, 6)
    dt = 0.5 * np.max(np.abs(pair.q_goal - pair.q_start) / solver.robot.velocity_limit) / 5
    q, _, ok = solver.solve_trajectory(a, b, knots, dt=dt)
    if ok:  # feasible only by leaving the straight line; every step must respect the bound
        assert np.all(np.abs(np.diff(q, axis=0)) <= solver.robot.velocity_limit * dt + 1e-6)


def test_pair_result_reaches_points_within_limits(panda_pairs, panda):
    _, pairs = panda_pairs
    for a, b, pair in pairs:
        np.testing.assert_allclose(panda.fk(pair.q_start), a, atol=1e-6)
        np.testing.assert_allclose(panda.fk(pair.q_goal), b, atol=1e-6)
        assert pair.arc_length == pytest.approx(np.linalg.norm(pair.q_goal - pair.q_start))


def test_unreachable_point_is_reported(panda):
    result = ArcLengthSolver(panda, starts=1).solve_pair([0.4, 0, 0.5], [3.0, 0.0, 0.5])
    assert not result.success and result.status == "UnreachableGoal"
    assert result.unreachable == (False, True) and not result.reachable


def test_nearest_equivalent_keeps_limits():
    lower, upper = np.full(2, -2 * np.pi), np.full(2, 2 * np.pi)
    q = np.array([-6.0, 1.0])
    shifted = nearest_equivalent(q, np.array([0.2, 1.1]), lower, upper)
    np.testing.assert_allclose(shifted, [-6.0 + 2 * np.pi, 1.0])
    assert np.all(shifted >= lower) and np.all(shifted <= upper)


def _check_dataset(path, robot, pairs):
    data, meta = load_dataset(path)
    assert data["x_start"].shape == (pairs, 3)
    assert data["q_start"].shape == (pairs, robot.num_positions)
    ok = data["success"]
    assert ok.mean() > 0.9
    for key_x, key_q in (("x_start", "q_start"), ("x_goal", "q_goal")):
        np.testing.assert_allclose(robot.fk(data[key_q][ok]), data[key_x][ok], atol=1e-6)
        assert np.all(data[key_q][ok] >= robot.position_lower - 1e-9)
        assert np.all(data[key_q][ok] <= robot.position_upper + 1e-9)
    np.testing.assert_allclose(data["arc_length"][ok],
                               np.linalg.norm(data["q_goal"] - data["q_start"], axis=1)[ok])
    assert meta["robot"] == robot.name and "drake" in meta["versions"]
    assert meta["sampled_points"] >= 2 * pairs
    return data


def test_dataset_small_run(tmp_path, ur5e):
    out = tmp_path / "ur5e.npz"
    DatasetWriter(DatasetConfig("ur5e", 12, chunk_size=4), out).run(workers=1, progress=False)
    _check_dataset(out, ur5e, 12)
    assert not (tmp_path / "ur5e.npz.parts").exists()


@pytest.mark.slow
def test_dataset_resumes_after_kill(tmp_path, panda):
    out = tmp_path / "gt.npz"
    cmd = [sys.executable, "-m", "drake_pickplace", "dataset", "--robot", "panda", "--pairs",
           "24", "--chunk-size", "3", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    parts = tmp_path / "gt.npz.parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("chunk_*.npz"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = sorted(p.name for p in parts.glob("chunk_*.npz"))
    assert 2 <= len(finished) < 8 and not out.exists()
    mtimes = {p.name: p.stat().st_mtime_ns for p in parts.glob("chunk_*.npz")}
    # Resume: finished chunks are not recomputed; the merged result equals a clean run.
    writer = DatasetWriter(DatasetConfig("panda", 24, chunk_size=3), out)
    assert len(writer.pending()) == 8 - len(finished)
    for name, mtime in mtimes.items():
        assert (parts / name).stat().st_mtime_ns == mtime
    writer.run(workers=1, progress=False)
    resumed = _check_dataset(out, panda, 24)
    clean = tmp_path / "clean.npz"
    DatasetWriter(DatasetConfig("panda", 24, chunk_size=3), clean).run(workers=1, progress=False)
    np.testing.assert_array_equal(resumed["x_start"], load_dataset(clean)[0]["x_start"])
    np.testing.assert_allclose(resumed["arc_length"], load_dataset(clean)[0]["arc_length"])


@pytest.mark.slow
def test_dataset_on_dask_local_cluster(tmp_path, ur5e):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "dask.npz"
    DatasetWriter(DatasetConfig("ur5e", 8, chunk_size=4), out).run(
        workers=2, engine="dask", progress=False)
    data = _check_dataset(out, ur5e, 8)
    local = tmp_path / "local.npz"
    DatasetWriter(DatasetConfig("ur5e", 8, chunk_size=4), local).run(workers=1, progress=False)
    np.testing.assert_allclose(data["arc_length"], load_dataset(local)[0]["arc_length"])


def test_interrupted_run_with_other_settings_is_refused(tmp_path):
    out = tmp_path / "x.npz"
    writer = DatasetWriter(DatasetConfig("ur5e", 4, chunk_size=2), out)
    writer._prepare_parts()
    with pytest.raises(ValueError, match="other settings"):
        DatasetWriter(DatasetConfig("ur5e", 4, chunk_size=2, seed=5), out).run(workers=1)


def _dataset_error(argv, capsys) -> str:
    """``drake-pickplace dataset ARGV`` in process: it must exit 2; its stderr."""
    from drake_pickplace.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["dataset", *argv])
    assert stop.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("args,message", [
    (["--robot", "kuka", "--pairs", "3"], "--robot: invalid choice: 'kuka'"),
    (["--robot", "panda", "--pairs", "0"], "must be at least 1"),
    (["--robot", "panda", "--pairs", "nan"], "not an integer"),
    (["--robot", "panda", "--pairs", "3", "--box", "moon"], "--box: invalid choice: 'moon'"),
    (["--robot", "panda", "--pairs", "3", "--engine", "spark"],
     "--engine: invalid choice: 'spark'"),
])
def test_dataset_bad_input(tmp_path, args, message, capsys):
    out = tmp_path / "bad.npz"
    start = time.time()
    assert message in _dataset_error([*args, "--out", str(out)], capsys)
    assert not out.exists() and time.time() - start < 30


def test_dataset_unwritable_output(capsys):
    assert "--out" in _dataset_error(["--robot", "panda", "--pairs", "3", "--out",
                                      "/proc/nope/x.npz"], capsys)


def test_periodic_equivalents_stay_in_limits_and_keep_fk(ur5e):
    from drake_pickplace.ik.joint_space import periodic_equivalents

    q = ur5e.random_configurations(2, np.random.default_rng(0))
    variants = periodic_equivalents(q, ur5e.position_lower, ur5e.position_upper)
    assert len(variants) > 2
    assert np.all(variants >= ur5e.position_lower - 1e-12)
    assert np.all(variants <= ur5e.position_upper + 1e-12)
    first = variants[np.all(np.isclose(np.mod(variants - q[0] + np.pi, 2 * np.pi), np.pi), 1)]
    np.testing.assert_allclose(ur5e.fk(first), np.tile(ur5e.fk(q[0]), (len(first), 1)),
                               atol=1e-9)
