"""Writes the walkthrough notebooks from the cells below (run: python notebooks/make_notebooks.py).

Each notebook reads ``DRAKE_PLANNING_QUICK=1`` to shorten its loops; the tests run them so.
"""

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
        "from drake_base.robots import get_robot\n"
        "from drake_base.tables import to_markdown\n"
        "from drake_pickplace.layout import random_layout\n"
        "from drake_pickplace.planning import plan_layout\n"
        "from drake_pickplace.replay import write_plan_html\n"
        "from drake_pickplace.sequencing import sequence_layout\n"
        "from drake_pickplace.task_space import SEED_BOX\n"
        "from drake_pickplace.value_functions import get_cost\n"
        "QUICK = os.environ.get('DRAKE_PLANNING_QUICK') == '1'\n"
        "robot = get_robot('panda')\n"
        "print(robot.describe())"),
    new_markdown_cell("## A layout\nPicks and places drawn uniformly among the reachable points "
                      "of x in [-0.8, 0.8], y in [-0.3, 0.3], z in [0.2, 0.8] m."),
    new_code_cell(
        "layout = random_layout(robot, 3 if QUICK else 10, SEED_BOX, np.random.default_rng(0))\n"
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
        "    ['metric-ik', 'jac-ik', 'pybullet-ik', 'multi-ik', 'robotsp', 'oracle']\n"
        "plans, rows = {}, []\n"
        "for executor in executors:\n"
        "    try:\n"
        "        plan = plan_layout(robot, layout, 'delan', executor, order=orders['delan'])\n"
        "        plans[executor] = plan\n"
        "        rows.append([executor, plan.arc_length, plan.duration, 'ok'])\n"
        "    except RuntimeError as e:\n"
        "        rows.append([executor, float('nan'), float('nan'), str(e)])\n"
        "print(to_markdown(['executor', 'joint arc (rad)', 'execution (s)', 'status'], rows))"),
    new_markdown_cell("## Replay\nA self-contained HTML file: open it in a browser."),
    new_code_cell(
        "os.makedirs('out', exist_ok=True)\n"
        "write_plan_html(robot, plans['metric-ik'], 'out/pick_and_place_replay.html')\n"
        "print('wrote out/pick_and_place_replay.html')"),
]


def write(name: str, cells) -> Path:
    nb = new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3",
                                                            "display_name": "Python 3",
                                                            "language": "python"}})
    path = HERE / name
    nbformat.write(nb, path)
    return path


NOTEBOOKS = {"pick_and_place.ipynb": PICK_AND_PLACE}

if __name__ == "__main__":
    for name, cells in NOTEBOOKS.items():
        print(f"wrote {write(name, cells)}")
