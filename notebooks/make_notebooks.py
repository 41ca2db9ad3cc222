"""Writes the walkthrough notebooks from the cells below and executes them, so they open with
their tables and figures (run: ``python notebooks/make_notebooks.py``; ``--no-execute`` writes
the cells alone, ``--quick`` executes the short loops).

Each notebook reads ``DRAKE_PLANNING_QUICK=1`` to shorten its loops; the tests run them so, and
check that the committed notebooks hold these cells with the outputs of one in-order run.
"""

import argparse
import os
import tempfile
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

PICK_AND_PLACE = [
    new_markdown_cell(
        "# Pick and place with a learned arc-length value function\n\n"
        "This walkthrough loads a robot, draws a layout in the method's task-space box, compares "
        "the sequencers (Euclidean, MLP, DeLaN edge costs in a capacity-1 vehicle routing "
        "problem) and the executors (DeLaN metric IK against Jacobian IK, PyBullet IK, "
        "multi-solution IK, RoboTSP and the oracle), and writes a Meshcat replay."),
    new_code_cell(
        "import os\n"
        "import numpy as np\n"
        "from drake_base import get_robot, to_markdown\n"
        "from drake_pickplace import (build_metric_ik_diagram, get_box, get_cost, plan_layout,\n"
        "                             random_layout, sequence_layout, write_plan_html)\n"
        "QUICK = os.environ.get('DRAKE_PLANNING_QUICK') == '1'\n"
        "robot = get_robot('panda')\n"
        "print(robot.describe())"),
    new_markdown_cell("## A layout\nPicks and places drawn uniformly among the reachable points "
                      "of x in [-0.8, 0.8], y in [-0.3, 0.3], z in [0.2, 0.8] m."),
    new_code_cell(
        "layout = random_layout(robot, 3 if QUICK else 10, get_box('seed'),\n"
        "                       np.random.default_rng(0))\n"
        "print(layout.to_yaml())"),
    new_markdown_cell("## Sequencers\nThe same routing problem with four edge costs; the "
                      "arc-length costs are in radians of joint travel."),
    new_code_cell(
        "orders = {}\n"
        "rows = []\n"
        "for name in ['euclidean', 'mlp', 'delan']:\n"
        "    result = sequence_layout(layout, get_cost('panda', name))\n"
        "    orders[name] = result['order']\n"
        "    rows.append([name, result['order'], result['cost'], result['units'],\n"
        "                 1e3 * result['cost_time_s'], 1e3 * result['solve_time_s']])\n"
        "print(to_markdown(['cost', 'order', 'tour cost', 'units', 'matrix ms', 'routing ms'], "
        "rows))"),
    new_markdown_cell("## Executors\nEach plan is checked (targets within 1 mm, joint limits) "
                      "and retimed with Toppra."),
    new_code_cell(
        "executors = ['metric-ik', 'multi-ik', 'oracle'] if QUICK else \\\n"
        "    ['metric-ik', 'metric-ik-sweep', 'jac-ik', 'pybullet-ik', 'multi-ik', 'robotsp',\n"
        "     'oracle']\n"
        "plans, rows = {}, []\n"
        "for executor in executors:\n"
        "    try:\n"
        "        plan = plan_layout(robot, layout, 'delan', executor, order=orders['delan'])\n"
        "        plans[executor] = plan\n"
        "        rows.append([executor, plan.arc_length, plan.duration, 'ok'])\n"
        "    except RuntimeError as e:\n"
        "        rows.append([executor, float('nan'), float('nan'), str(e)])\n"
        "print(to_markdown(['executor', 'joint arc (rad)', 'execution (s)', 'status'], rows))"),
    new_markdown_cell("## The plans side by side\nJoint arc length (the learned value's "
                      "quantity) and the flange's path of each plan that arrived."),
    new_code_cell(
        "import matplotlib.pyplot as plt\n"
        "fig = plt.figure(figsize=(11, 4))\n"
        "ax = fig.add_subplot(1, 2, 1)\n"
        "names = list(plans)\n"
        "ax.barh(names, [plans[n].arc_length for n in names], color='tab:blue')\n"
        "ax.invert_yaxis(); ax.set_xlabel('joint arc length (rad)')\n"
        "ax3 = fig.add_subplot(1, 2, 2, projection='3d')\n"
        "for n in names:\n"
        "    p = robot.fk(plans[n].q)\n"
        "    ax3.plot(p[:, 0], p[:, 1], p[:, 2], lw=1, label=n)\n"
        "targets = np.asarray(plans[names[0]].targets)\n"
        "ax3.scatter(targets[:, 0], targets[:, 1], targets[:, 2], c='k', s=12)\n"
        "ax3.set_title('flange paths'); ax3.legend(fontsize=7)\n"
        "fig.tight_layout()"),
    new_markdown_cell("## Replay\nA self-contained HTML file: open it in a browser."),
    new_code_cell(
        "os.makedirs('out', exist_ok=True)\n"
        "shown = 'metric-ik' if 'metric-ik' in plans else next(iter(plans))\n"
        "write_plan_html(robot, plans[shown], 'out/pick_and_place_replay.html')\n"
        "print('wrote out/pick_and_place_replay.html, the', shown, 'plan')"),
    new_markdown_cell(
        "## The metric-IK loop as a Drake Diagram\n"
        "The same executor as Drake systems: `MetricIKController` holds a joint-velocity command "
        "between ticks, a `ValueFunction` feeds it the DeLaN metric H at the flange, and an "
        "integrator plays a velocity-controlled arm. Parts are named subsystems."),
    new_code_cell(
        "from pydrake.systems.analysis import Simulator\n"
        "goal = np.array([0.4, -0.2, 0.4])\n"
        "diagram = build_metric_ik_diagram(robot, get_cost('panda', 'delan'), goal,\n"
        "                                  q0=robot.nominal_q)\n"
        "simulator = Simulator(diagram)\n"
        "simulator.AdvanceTo(2.0 if QUICK else 4.0)\n"
        "q = diagram.GetOutputPort('q').Eval(simulator.get_context())\n"
        "print('flange', robot.fk(q).round(4), 'goal', goal, 'distance (mm)',\n"
        "      round(1e3 * float(np.linalg.norm(robot.fk(q) - goal)), 2))\n"
        "print([s.get_name() for s in diagram.GetSystems()])"),
]


VISUAL_SERVOING = [
    new_markdown_cell(
        "# Real-time visual servoing (RTVS) in a Drake Diagram\n\n"
        "A free-flying camera (an `RgbdSensor` on a MultibodyPlant body) must reach the pose from "
        "which a goal image was taken. Each MPC step: DIS optical flow to the goal image, a "
        "two-view depth proxy from the flow between the last two images with the sigmoid "
        "normalisation (eq. 3.7), the interaction matrix as the predictive model, and the "
        "DirectionNN trained online by differentiable cross-entropy sampling."),
    new_code_cell(
        "import os\n"
        "import numpy as np\n"
        "import matplotlib.pyplot as plt\n"
        "%config InlineBackend.figure_formats = ['jpeg']  # photographs: small notebook files\n"
        "import torch\n"
        "torch.set_num_threads(1)\n"
        "from drake_rtvs import (CONVERGED, SceneRenderer, ServoOptions, build_servo_diagram,\n"
        "                        compose_frame, load_scene, render_at, run_servo,\n"
        "                        shipped_scenes, write_run_html, write_run_video)\n"
        "QUICK = os.environ.get('DRAKE_PLANNING_QUICK') == '1'\n"
        "print(shipped_scenes())\n"
        "scene = load_scene('gallery_easy')"),
    new_markdown_cell("## The start and the goal\nScenes are YAML files (see `models/scenes/`)."),
    new_code_cell(
        "start, _ = render_at(scene, scene.X_WC_initial)\n"
        "goal, goal_depth = render_at(scene, scene.X_WC_goal)\n"
        "fig, axes = plt.subplots(1, 3, figsize=(15, 4))\n"
        "for ax, image, title in zip(axes, (start, goal, goal_depth), ('start', 'goal', 'goal depth')):\n"
        "    ax.imshow(image)\n"
        "    ax.set_title(title)\n"
        "    ax.axis('off')\n"
        "os.makedirs('out', exist_ok=True)\n"
        "fig.savefig('out/start_goal.png')"),
    new_markdown_cell("## One RTVS run\nThe Simulator runs the camera, the renderer and the "
                      "controller (a LeafSystem holding its twist between ticks) together."),
    new_code_cell(
        "rtvs = run_servo(scene, ServoOptions(controller='rtvs',\n"
        "                                     max_steps=150 if QUICK else 600))\n"
        "print(rtvs.status, rtvs.steps, 'steps; final error', round(100 * "
        "rtvs.final_translation_error, 2), 'cm', round(rtvs.final_rotation_error_deg, 2), 'deg')\n"
        "print('median controller time', 1e3 * np.median(rtvs.t_control), 'ms; flow', "
        "1e3 * np.median(rtvs.t_flow), 'ms')"),
    new_markdown_cell("## What the camera saw\nGoal | current | difference at a few steps of the "
                      "run (the frames of `drake-rtvs servo --video`); the whole run as a video "
                      "file."),
    new_code_cell(
        "renderer = SceneRenderer(scene)\n"
        "fig, axes = plt.subplots(3, 1, figsize=(10, 9))\n"
        "for ax, k in zip(axes, [0, rtvs.steps // 8, rtvs.steps]):\n"
        "    frame = compose_frame(goal, renderer.image(rtvs.X_WC[k]),\n"
        "                          f'step {k}: photometric error {rtvs.photometric_error[k]:,.0f}')\n"
        "    ax.imshow(frame); ax.axis('off')\n"
        "fig.tight_layout()\n"
        "print('wrote', write_run_video(scene, 'out/rtvs_view.mp4', rtvs.X_WC,\n"
        "                               rtvs.photometric_error, max_frames=120))"),
    new_markdown_cell("## Baseline comparison\nDFVS, the single-step flow-based IBVS, on the "
                      "same scene, camera, flow and stopping rule (the benchmark, `drake-rtvs "
                      "benchmark`, adds DeepMPCVS, MPC+NN and photometric servoing)."),
    new_code_cell(
        "dfvs = run_servo(scene, ServoOptions(controller='dfvs',\n"
        "                                     max_steps=150 if QUICK else 600))\n"
        "fig, ax = plt.subplots(figsize=(7, 4))\n"
        "for name, run in (('rtvs', rtvs), ('dfvs', dfvs)):\n"
        "    t = np.concatenate([[0], np.cumsum(run.t_control + run.t_flow)])\n"
        "    ax.plot(t, run.photometric_error, label=f'{name} ({run.status}, {run.steps} steps)')\n"
        "ax.axhline(CONVERGED, color='k', ls='--')\n"
        "ax.set_yscale('log'); ax.set_xlabel('compute time (s)'); ax.legend()\n"
        "fig.savefig('out/error_vs_time.png')\n"
        "write_run_html(scene, rtvs.X_WC, 'out/rtvs_replay.html', 0.1)\n"
        "print('wrote out/rtvs_replay.html')"),
    new_markdown_cell(
        "## The Diagram itself\n"
        "`run_servo` builds this Diagram and simulates it; a script can build it directly and "
        "reach the parts by name. The controller keeps its status, its per-step record and its "
        "law in the Context."),
    new_code_cell(
        "from pydrake.systems.analysis import Simulator\n"
        "diagram = build_servo_diagram(scene, ServoOptions(controller='dfvs'), goal, goal_depth)\n"
        "print([s.get_name() for s in diagram.GetSystems()])\n"
        "simulator = Simulator(diagram)\n"
        "simulator.AdvanceTo(1.0)\n"
        "controller = diagram.GetSubsystemByName('controller')\n"
        "context = controller.GetMyContextFromRoot(simulator.get_context())\n"
        "print('status', controller.status(context).label, 'twist',\n"
        "      diagram.GetOutputPort('twist').Eval(simulator.get_context()).round(3))"),
    new_markdown_cell(
        "## Eye-in-hand: the camera on the arm\n"
        "An eye-in-hand scene (`models/scenes/eye_in_hand/`) has a `robot` block instead of the "
        "two camera poses: the arm, its start and goal joint angles and the camera's pose in "
        "the flange frame. The `RgbdSensor` rides the flange in the same plant as the arm, and "
        "the controller's camera twist becomes joint velocities through Drake's "
        "`DoDifferentialInverseKinematics` under the arm's position, velocity and acceleration "
        "limits (the `camera_kinematics` subsystem is then an `ArmKinematics`)."),
    new_code_cell(
        "from drake_rtvs import shipped_scenes\n"
        "print(shipped_scenes('eye-in-hand'))\n"
        "desk = load_scene('desk_panda_close')\n"
        "print(desk.kind, desk.arm.robot, 'q_initial', desk.arm.q_initial)\n"
        "desk_goal, desk_depth = render_at(desk, q=desk.arm.q_goal)\n"
        "arm_diagram = build_servo_diagram(desk, ServoOptions(controller='rtvs'), desk_goal,\n"
        "                                  desk_depth)\n"
        "print([s.get_name() for s in arm_diagram.GetSystems()])\n"
        "arm_simulator = Simulator(arm_diagram)\n"
        "arm_simulator.AdvanceTo(2.0 if QUICK else 40.0)\n"
        "arm_context = arm_simulator.get_context()\n"
        "q_path = arm_diagram.GetSubsystemByName('q_log').FindLog(arm_context).data().T\n"
        "X_path = arm_diagram.GetSubsystemByName('pose_log').FindLog(arm_context).data().T\n"
        "X_path = X_path.reshape(-1, 4, 4)\n"
        "print('joint angles now', arm_diagram.GetOutputPort('q').Eval(arm_context).round(3))\n"
        "print('camera error (m)', np.linalg.norm(X_path[-1, :3, 3] - desk.X_WC_goal[:3, 3]))\n"
        "print('events (limit, singular, scaled, refused, min singular value)',\n"
        "      arm_diagram.GetOutputPort('arm_events').Eval(arm_context))\n"
        "write_run_html(desk, X_path, 'out/eye_in_hand_replay.html', 0.1, q=q_path)\n"
        "print('wrote out/eye_in_hand_replay.html')\n"
        "now, _ = render_at(desk, q=q_path[-1])\n"
        "plt.figure(figsize=(12, 4)); plt.axis('off')\n"
        "plt.imshow(compose_frame(desk_goal, now, 'eye-in-hand: goal | now | difference'))"),
]


def notebook(cells):
    return new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3",
                                                              "display_name": "Python 3",
                                                              "language": "python"}})


def execute(nb, quick: bool = False, timeout: int = 1800):
    """Runs ``nb`` in place in a scratch folder (its outputs are not kept) and returns it."""
    from nbclient import NotebookClient

    previous = os.environ.get("DRAKE_PLANNING_QUICK")
    os.environ["DRAKE_PLANNING_QUICK"] = "1" if quick else "0"
    try:
        with tempfile.TemporaryDirectory() as folder:
            NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                           resources={"metadata": {"path": folder}}).execute()
    finally:
        if previous is None:
            os.environ.pop("DRAKE_PLANNING_QUICK")
        else:
            os.environ["DRAKE_PLANNING_QUICK"] = previous
    return nb


def write(name: str, cells, run: bool = True, quick: bool = False) -> Path:
    nb = notebook(cells)
    if run:
        execute(nb, quick)
    path = HERE / name
    nbformat.write(nb, path)
    return path


NOTEBOOKS = {"pick_and_place.ipynb": PICK_AND_PLACE,
             "visual_servoing.ipynb": VISUAL_SERVOING}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-execute", dest="execute", action="store_false",
                        help="write the cells without outputs")
    parser.add_argument("--quick", action="store_true", help="execute the short loops")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"notebooks to write: {', '.join(NOTEBOOKS)} (default: all)")
    args = parser.parse_args()
    unknown = [n for n in args.names if n not in NOTEBOOKS]
    if unknown:
        parser.error(f"unknown notebooks {unknown}; choose from {', '.join(NOTEBOOKS)}")
    for name in args.names or NOTEBOOKS:
        print(f"wrote {write(name, NOTEBOOKS[name], args.execute, args.quick)}", flush=True)
