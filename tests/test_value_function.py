import subprocess
import sys

import numpy as np
import pytest
import torch
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_pickplace.execution.systems import ValueFunction
from drake_pickplace.learning import networks
from drake_pickplace.learning.checkpoints import (
    load_checkpoint,
    save_checkpoint,
    shipped_checkpoint,
)
from drake_pickplace.learning.networks import DelanValue, MlpValue
from drake_pickplace.learning.training import TrainConfig, train
from drake_pickplace.learning.value_functions import NetworkCost
from drake_pickplace.reports.value_report import (
    evaluate_heldout,
    evaluate_split,
    inference_benchmark,
)

ROBOTS = ["panda", "ur5e"]
#: What the shipped models reach on the held-out pairs (models/value_functions/README.md): held-out
#: MSE below 0.7 x that of the same network in the thesis configuration, median relative error.
MSE_RATIO = 0.7
MEDIAN_RELATIVE = {"delan": 0.02, "mlp": 0.023}


def _points(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 3, generator=g) * 1.6 - 0.8


@pytest.mark.parametrize("diagonal", ["softplus", "relu"])
def test_metric_is_positive_definite_and_v_vanishes_on_diagonal(diagonal):
    torch.manual_seed(0)
    model = DelanValue(diagonal=diagonal)
    if diagonal == "relu":  # a dead ReLU diagonal: only eps * I keeps H definite
        torch.nn.init.constant_(model.diag_head.bias, -10.0)
    a, b = _points(500, 1), _points(500, 2)
    with torch.no_grad():
        H = model.metric(a, b)
        assert torch.allclose(H, H.transpose(-1, -2))
        assert torch.linalg.eigvalsh(H).min() > 0
        assert torch.all(model(a, a) == 0)
        dx = a - b
        v = torch.einsum("ni,nij,nj->n", dx, H, dx)
        assert torch.allclose(model(a, b), v, rtol=1e-4, atol=1e-6)


MODEL_OPTIONS = [{}, {"features": "polar"}, {"features": "polar", "symmetric": True}]
CYLINDRICAL = {"features": "polar", "symmetric": True, "displacement": "cylindrical"}


@pytest.mark.parametrize("kind,options", [
    *((kind, options) for kind in (DelanValue, MlpValue) for options in MODEL_OPTIONS),
    (DelanValue, CYLINDRICAL)])
@pytest.mark.parametrize("block", [networks.PAIR_BLOCK, 20])
def test_cost_matrix_matches_pairwise_evaluation(kind, options, block, monkeypatch):
    monkeypatch.setattr(networks, "PAIR_BLOCK", block)  # 20: several blocks of 2 rows
    torch.manual_seed(0)
    model = kind(**options).eval()
    p = _points(9)
    with torch.no_grad():
        C = model.cost_matrix(p)
        i, j = torch.meshgrid(torch.arange(9), torch.arange(9), indexing="ij")
        pairwise = model.arc_length(p[i.ravel()], p[j.ravel()]).reshape(9, 9)
    assert torch.allclose(C, pairwise, rtol=1e-4, atol=1e-5)
    if options.get("symmetric"):
        assert torch.allclose(C, C.T, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("features", ["xyz", "polar"])
def test_symmetric_delan_is_symmetric_with_a_definite_metric(features):
    torch.manual_seed(0)
    model = DelanValue(features=features, symmetric=True)
    a, b = _points(300, 1), _points(300, 2)
    with torch.no_grad():
        assert torch.allclose(model(a, b), model(b, a), rtol=1e-6)
        H = model.metric(a, b)
        assert torch.allclose(H, model.metric(b, a))
        assert torch.linalg.eigvalsh(H).min() > 0
        dx = a - b
        assert torch.allclose(model(a, b), torch.einsum("ni,nij,nj->n", dx, H, dx), rtol=1e-4,
                              atol=1e-6)


def test_cylindrical_displacement_turns_around_the_base():
    """d = (angle the short way round, radial, height differences): two points on a circle
    around the base axis are apart by their angle, not by their chord, and J (the derivative)
    maps the xyz error metric IK weighs back onto d."""
    a = torch.tensor([[0.5, 0.0, 0.3], [0.0, 0.4, 0.2]], dtype=torch.float64)
    b = torch.tensor([[-0.5, 1e-9, 0.3], [0.4, 0.0, 0.5]], dtype=torch.float64)
    d = networks.displacement(a, b, "cylindrical")
    assert torch.allclose(d[0], torch.tensor([-np.pi, 0.0, 0.0], dtype=torch.float64), atol=1e-8)
    assert torch.allclose(d[1], torch.tensor([np.pi / 2, 0.0, -0.3], dtype=torch.float64))
    assert torch.equal(networks.displacement(b, a, "cylindrical")[1], -d[1])
    for x, y in zip(_points(20, 3).double(), _points(20, 4).double()):
        J = networks.displacement_jacobian(x, "cylindrical")
        numeric = torch.autograd.functional.jacobian(
            lambda p, y=y: networks.displacement(p, y, "cylindrical"), x)
        assert torch.allclose(J, numeric, atol=1e-9)
        e = networks.displacement_in_xyz(x, y, "cylindrical")
        assert torch.allclose(J @ e, networks.displacement(x, y, "cylindrical"), atol=1e-9)


def test_cylindrical_delan_metric_and_error_give_v():
    torch.manual_seed(0)
    model = DelanValue(**CYLINDRICAL).eval()
    a, b = _points(300, 1), _points(300, 2)
    with torch.no_grad():
        assert torch.allclose(model(a, b), model(b, a), rtol=1e-6)
        H, e = model.metric(a, b), model.error(a, b)
        assert torch.allclose(H, H.transpose(-1, -2), atol=1e-6)
        assert torch.linalg.eigvalsh(H.double()).min() > 0
        assert torch.allclose(model(a, b), torch.einsum("ni,nij,nj->n", e, H, e), rtol=1e-4,
                              atol=1e-6)
    with pytest.raises(ValueError, match="displacement must be one of"):
        DelanValue(displacement="spherical")
    with pytest.raises(ValueError, match="is a DeLaN option"):
        TrainConfig(model="mlp", displacement="cylindrical").model_kwargs()


@pytest.mark.parametrize("options", [{}, {"diagonal": "relu"}, {"features": "polar"},
                                     {"features": "polar", "symmetric": True,
                                      "displacement": "cylindrical"}])
def test_one_pair_metric_in_numpy_is_the_networks(options):
    """The numpy twin metric IK calls each step gives the torch model's H and error (float32
    against float64), also through NetworkCost, whose batches stay with torch."""
    from drake_pickplace.learning.point_metric import PointMetric

    torch.manual_seed(1)
    model = DelanValue(**options).eval()
    for layer in (model.layer1, model.layer2, model.diag_head, model.off_head):
        torch.nn.init.normal_(layer.bias, std=0.5)  # (away from the relus' kinks)
    model.normalizer.mean.normal_(0.0, 0.2)
    model.normalizer.std.uniform_(0.3, 1.0)
    a, b = _points(50, 3), _points(50, 4)
    with torch.no_grad():
        H, e = model.metric(a, b).double().numpy(), model.error(a, b).double().numpy()
    point, cost = PointMetric(model), NetworkCost(model, {})
    for k in range(len(a)):
        for metric, error in ((point.metric, point.error), (cost.metric, cost.error)):
            x, y = a[k].numpy(), b[k].numpy()
            np.testing.assert_allclose(metric(x, y), H[k], rtol=1e-4, atol=1e-5 * abs(H[k]).max())
            np.testing.assert_allclose(error(x, y), e[k], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(cost.metric(a.numpy(), b.numpy()), H, rtol=1e-6)


@pytest.mark.parametrize("options", [{}, {"features": "polar", "symmetric": True,
                                      "lr_schedule": "cosine", "loss": "relative"},
                                     {"features": "polar", "displacement": "cylindrical"}])
def test_training_is_deterministic_and_learns(panda, options):
    rng = np.random.default_rng(0)
    x_i, x_j = rng.uniform(-0.5, 0.5, (2, 400, 3))
    data = {"x_start": x_i, "x_goal": x_j, "success": np.ones(400, bool),
            "arc_length": 2.0 * np.linalg.norm(x_i - x_j, axis=1)}
    config = TrainConfig(max_epochs=15, patience=None, learning_rate=3e-3, **options)
    first = train(data, config, progress=False)
    second = train(data, config, progress=False)
    assert first[2]["test"] == second[2]["test"]
    assert first[2]["test"]["median_relative"] < 0.5
    assert first[2]["test"]["p90_relative"] >= first[2]["test"]["median_relative"]


def test_old_checkpoint_format_loads(tmp_path):
    """Checkpoints from before the features/symmetric options (no such kwargs) still load."""
    old = tmp_path / "old.pt"
    model = DelanValue()
    save_checkpoint(old, model, "panda", {"hidden": 64, "diagonal": "softplus"}, {}, {})
    loaded, _ = load_checkpoint(old)
    assert loaded.features == "xyz" and not loaded.symmetric
    a, b = _points(5, 1), _points(5, 2)
    with torch.no_grad():
        assert torch.equal(loaded(a, b), model.eval()(a, b))


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("kind", ["delan", "mlp"])
@pytest.mark.parametrize("variant", [None, "thesis"])
def test_shipped_models_reach_reported_errors(robot, kind, variant):
    _, meta = load_checkpoint(shipped_checkpoint(robot, kind, variant), robot, kind)
    measured = evaluate_split(robot, kind, variant=variant)
    for split in ("train", "test"):
        for key in ("mse", "median_relative"):
            assert measured[split][key] == pytest.approx(meta["metrics"][split][key], rel=1e-3)


@pytest.mark.parametrize("robot", ROBOTS)
def test_thesis_configuration_delan_beats_mlp_on_heldout_pairs(robot):
    delan = evaluate_heldout(robot, "delan", variant="thesis")
    mlp = evaluate_heldout(robot, "mlp", variant="thesis")
    assert delan["mse"] < mlp["mse"] and delan["median_relative"] < mlp["median_relative"]


@pytest.mark.parametrize("robot", ROBOTS)
def test_shipped_delan_beats_mlp_on_heldout_pairs(robot):
    """Same data and training; the DeLaN's cylindrical displacement is what makes the difference
    (models/value_functions/README.md: 47% / 7% lower held-out MSE)."""
    delan, mlp = evaluate_heldout(robot, "delan"), evaluate_heldout(robot, "mlp")
    assert delan["mse"] < mlp["mse"] and delan["median_relative"] < mlp["median_relative"]
    assert delan["p90_relative"] < mlp["p90_relative"]


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("kind", ["delan", "mlp"])
def test_shipped_models_beat_thesis_configuration_on_heldout_pairs(robot, kind):
    new = evaluate_heldout(robot, kind)
    thesis = evaluate_heldout(robot, kind, variant="thesis")
    assert new["mse"] < MSE_RATIO * thesis["mse"]
    assert new["median_relative"] < MEDIAN_RELATIVE[kind]
    assert new["p90_relative"] < thesis["p90_relative"]


def test_inference_benchmark_times_cost_matrix_and_matmul():
    r = inference_benchmark("panda", objects=5, repeats=3)
    assert r["points"] == 11 and r["threads"] == 1
    assert r["cost_matrix_ms"] > 0 and r["matmul_cpu_ms"] > 0
    assert r["ratio"] == pytest.approx(r["cost_matrix_ms"] / r["matmul_ms"])


def test_value_function_system_in_diagram():
    cost = NetworkCost.load("panda", "delan")
    x, goal = np.array([0.4, 0.1, 0.4]), np.array([-0.3, 0.2, 0.5])
    builder = DiagramBuilder()
    system = builder.AddSystem(ValueFunction(cost))
    builder.Connect(builder.AddSystem(ConstantVectorSource(x)).get_output_port(),
                    system.GetInputPort("position"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(goal)).get_output_port(),
                    system.GetInputPort("goal"))
    diagram = builder.Build()
    context = system.GetMyContextFromRoot(diagram.CreateDefaultContext())
    value = system.GetOutputPort("value").Eval(context)
    H = system.GetOutputPort("metric").Eval(context).reshape(3, 3)
    assert value[0] == pytest.approx(cost.arc_length(x[None], goal[None])[0], rel=1e-6)
    e = system.GetOutputPort("error").Eval(context)  # the shipped DeLaN: cylindrical
    assert value[0] == pytest.approx(np.sqrt(e @ H @ e), rel=1e-4)
    assert not np.allclose(e, x - goal)


def test_bad_checkpoints_are_rejected(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="damaged"):
        load_checkpoint(junk)
    with pytest.raises(ValueError, match="trained for robot 'panda'"):
        load_checkpoint(shipped_checkpoint("panda", "delan"), robot="ur5e")
    with pytest.raises(ValueError, match="holds a 'delan' model"):
        load_checkpoint(shipped_checkpoint("panda", "delan"), kind="mlp")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(shipped_checkpoint("panda", "delan").read_bytes()[:500])
    with pytest.raises(ValueError, match="damaged"):
        load_checkpoint(truncated)
    other = tmp_path / "other.pt"
    save_checkpoint(other, DelanValue(hidden=8), "panda", {"hidden": 16}, {}, {})
    with pytest.raises(ValueError, match="does not match"):
        load_checkpoint(other)


def test_value_cli(tmp_path):
    query = tmp_path / "q.npz"
    rng = np.random.default_rng(0)
    np.savez(query, x_start=rng.uniform(0.3, 0.5, (4, 3)), x_goal=rng.uniform(0.3, 0.5, (4, 3)))
    for model in ("euclidean", "delan"):
        out = tmp_path / f"{model}.npz"
        subprocess.run([sys.executable, "-m", "drake_pickplace", "value", "--robot", "panda",
                        "--model", model, "--query", str(query), "--out", str(out)], check=True,
                       capture_output=True)
        with np.load(out) as f:
            assert f["value"].shape == (4,) and np.all(f["value"] > 0)
    np.savez(query, x_start=np.full((2, 3), np.nan), x_goal=np.zeros((2, 3)))
    bad = subprocess.run([sys.executable, "-m", "drake_pickplace", "value", "--robot", "panda",
                          "--model", "delan", "--query", str(query), "--out",
                          str(tmp_path / "x.npz")], capture_output=True, text=True)
    assert bad.returncode == 2 and "non-finite" in bad.stderr
