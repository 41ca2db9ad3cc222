"""The same task executed by metric IK and by value-ik: joint paths side by side (PNG + CSV)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_base.figures import new_figure, save_figure
from drake_base.robots import get_robot

EXECUTORS_SHOWN = ("metric-ik", "value-ik")


def value_ik_figure(robot_name: str, out_dir, objects: int = 6, seed: int = 0,
                    box: str = "seed", sequencer: str = "delan") -> Path:
    """Plans benchmark layout 0 of ``objects`` objects in ``box`` (the benchmark's layouts, same
    ``seed``) in one ``sequencer`` order with both executors; joint positions over the retimed
    time, one panel each; returns the PNG's path."""
    from drake_pickplace.execution.legs import ExecutorSettings
    from drake_pickplace.execution.planning import layout_order, plan_layout
    from drake_pickplace.reports.benchmark import benchmark_layout

    robot = get_robot(robot_name)
    layout = benchmark_layout(robot, box, objects, 0, seed)
    order = layout_order(robot, layout, sequencer)
    plans = {name: plan_layout(robot, layout, sequencer, name, ExecutorSettings(seed=0),
                               order=order) for name in EXECUTORS_SHOWN}
    fig, axes = new_figure(1, len(plans), figsize=(12, 4), sharey=True)
    rows = []
    for ax, (name, plan) in zip(np.atleast_1d(axes), plans.items()):
        for j, joint in enumerate(robot.joint_names):
            ax.plot(plan.t, plan.q[:, j], lw=1.2, label=joint)
        ax.plot(plan.t[plan.target_index], plan.q[plan.target_index], "k.", ms=3)
        ax.set_title(f"{name}: {plan.arc_length:.2f} rad, {plan.duration:.1f} s")
        ax.set_xlabel("time (s, Toppra)")
        rows += [[name, float(t), *map(float, q)] for t, q in zip(plan.t, plan.q)]
    np.atleast_1d(axes)[0].set_ylabel("joint position (rad)")
    np.atleast_1d(axes)[-1].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{robot_name}, {objects} objects ({box} box, layout 0, seed {seed}), "
                 f"{sequencer} order {order}")
    fig.tight_layout()
    stem = Path(out_dir) / f"value_ik_vs_metric_ik_{robot_name}_{objects}"
    return save_figure(fig, stem, ["executor", "t_s", *robot.joint_names], rows,
                       f"Joint paths of metric-ik and value-ik, {robot_name}, {objects} objects")
