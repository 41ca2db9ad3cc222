"""The figure functions on tiny inputs: each writes a PNG that is not blank and its CSV."""

import numpy as np
import pytest


def assert_figure(png):
    import matplotlib.image

    assert png.exists() and png.with_suffix(".csv").exists() and png.with_suffix(".md").exists()
    image = matplotlib.image.imread(png)[..., :3]
    drawn = np.mean(np.any(image < 0.9, axis=2))  # share of pixels that are not near-white
    assert image.std() > 0.02 and drawn > 0.01, f"{png.name} looks blank ({drawn:.3%} drawn)"
    assert len(png.with_suffix(".csv").read_text().splitlines()) >= 2  # header + numbers


@pytest.fixture(scope="module")
def legs(panda):
    from drake_pickplace.execution.legs import joint_line

    q0 = panda.nominal_q
    q1 = q0 + np.linspace(0.3, -0.3, panda.num_positions)
    bent = q0 + 0.5 * (q1 - q0) + 0.2
    return {"multi-ik": joint_line(q0, q1),
            "jac-ik": np.vstack([joint_line(q0, bent), joint_line(bent, q1)[1:]])}


def test_fig_4_4(tmp_path, panda, legs):
    from drake_pickplace.reports.figures import fig_4_4

    assert_figure(fig_4_4(panda, legs, tmp_path / "fig_4_4"))


def test_fig_4_7(tmp_path):
    from drake_pickplace.reports.figures import fig_4_7

    rng = np.random.default_rng(0)
    runs = [{"robot": "panda", "objects": m, "layout": k, "sequencer": "delan", "executor": e,
             "arc_length": float(rng.uniform(5, 9) * m / 4), "status": "ok"}
            for m in (4, 6) for k in range(3) for e in ("metric-ik", "jac-ik", "oracle")]
    runs[0]["status"] = "failed: target 3"
    assert_figure(fig_4_7(runs, tmp_path / "fig_4_7"))
    assert "failed" in (tmp_path / "fig_4_7.csv").read_text()


def test_fig_4_8_spread_follows_path_length(tmp_path, legs):
    from drake_pickplace.reports.figures import fig_4_8, trajectory_spread

    png = fig_4_8(legs, tmp_path / "fig_4_8", points_per_executor=30)
    assert_figure(png)
    square = np.array([[0, 0], [0, 2], [2, 0], [2, 2]], float)
    assert trajectory_spread(square) == pytest.approx(np.sqrt(2))


def test_fig_3_4_and_3_5(tmp_path):
    from drake_rtvs.reports.figures import error_image, fig_3_4, fig_3_5

    K = 40
    pe = np.geomspace(9000, 300, K + 1)
    velocity = np.outer(np.geomspace(0.5, 0.01, K), np.ones(6))
    assert_figure(fig_3_4(pe, pe[:-1] / 10, velocity, tmp_path / "fig_3_4"))
    rng = np.random.default_rng(0)
    goal = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    finals = {("a", "rtvs"): (goal, goal, 0.0), ("a", "dfvs"): (255 - goal, goal, 9000.0),
              ("b", "rtvs"): (np.roll(goal, 3, axis=1), goal, 2000.0)}
    assert_figure(fig_3_5(finals, tmp_path / "fig_3_5"))
    assert error_image(goal, goal).max() == 0.0
    assert error_image(np.zeros_like(goal), np.full_like(goal, 255)).min() == 1.0
