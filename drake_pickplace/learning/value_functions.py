"""Edge costs between end-effector positions, one interface for all: Euclidean, MLP, DeLaN, exact.

Every cost is in the units of the ground truth's ``arc_length`` (radians of joint travel), except
``euclidean``, which is in metres (it is only ever compared with itself, e.g. by the sequencer).
"""

from __future__ import annotations

import numpy as np
import torch

from drake_base.robots import Robot, get_robot
from drake_pickplace.learning.checkpoints import (
    load_checkpoint,
    require_cell_network,
    require_network,
)
from drake_pickplace.learning.networks import DelanValue
from drake_pickplace.learning.point_metric import PointMetric

#: Every edge cost, and those that are learned networks.
COSTS = ("euclidean", "mlp", "delan", "exact")
NETWORKS = ("delan", "mlp")


class EuclideanCost:
    name = "euclidean"
    units = "m"

    def arc_length(self, x_i, x_j) -> np.ndarray:
        return np.linalg.norm(np.asarray(x_i) - np.asarray(x_j), axis=-1)

    def cost_matrix(self, points) -> np.ndarray:
        points = np.asarray(points, float)
        return np.linalg.norm(points[:, None] - points[None], axis=-1)

    def metric(self, x, x_goal) -> np.ndarray:
        return np.eye(3)

    def error(self, x, x_goal) -> np.ndarray:
        return np.asarray(x, float) - np.asarray(x_goal, float)


class NetworkCost:
    """A trained value network (``delan`` or ``mlp``); torch inference, float32, except a
    DeLaN's metric and error of one pair, in numpy (:class:`PointMetric`, float64)."""

    units = "rad"

    def __init__(self, model: torch.nn.Module, meta: dict):
        self.model = model
        self.meta = meta
        self.name = model.kind

    @classmethod
    def load(cls, robot: str, kind: str, checkpoint=None, cell: str | None = None
             ) -> NetworkCost:
        """``checkpoint``, else ``cell``'s own network (with a cell), else ``robot``'s."""
        if checkpoint is not None:
            path = checkpoint
        else:
            path = require_network(robot, kind) if cell is None else require_cell_network(cell,
                                                                                          kind)
        cost = cls(*load_checkpoint(path, robot=robot, kind=kind))
        trained_on = cost.meta.get("cell")
        if cell is not None and trained_on != cell:
            raise ValueError(f"checkpoint {str(path)!r} was trained "
                             + (f"on the cell {trained_on!r}" if trained_on else "without a cell")
                             + f", not on {cell!r}")
        return cost

    def arc_length(self, x_i, x_j) -> np.ndarray:
        with torch.inference_mode():
            return self.model.arc_length(torch.as_tensor(np.asarray(x_i), dtype=torch.float32),
                                         torch.as_tensor(np.asarray(x_j), dtype=torch.float32)
                                         ).double().numpy()

    def cost_matrix(self, points) -> np.ndarray:
        with torch.inference_mode():
            C = self.model.cost_matrix(torch.as_tensor(np.asarray(points), dtype=torch.float32))
        C = C.double().numpy()
        np.fill_diagonal(C, 0.0)
        return C

    def _point_metric(self, x, x_goal) -> PointMetric | None:
        """The numpy twin of a DeLaN for one pair (x, x_goal each (3,)), made at first use (the
        model's weights as they are then); ``None`` for batches and other models."""
        if not isinstance(self.model, DelanValue) or np.ndim(x) != 1 or np.ndim(x_goal) != 1:
            return None
        if "_point" not in self.__dict__:
            self._point = PointMetric(self.model)
        return self._point

    def metric(self, x, x_goal) -> np.ndarray:
        if not hasattr(self.model, "metric"):
            raise ValueError(f"the {self.name!r} model has no metric H (use delan)")
        if (point := self._point_metric(x, x_goal)) is not None:
            return point.metric(x, x_goal)
        with torch.inference_mode():
            H = self.model.metric(torch.as_tensor(np.asarray(x), dtype=torch.float32),
                                  torch.as_tensor(np.asarray(x_goal), dtype=torch.float32))
        return H.double().numpy()

    def error(self, x, x_goal) -> np.ndarray:
        """The xyz error that H weighs: x - x_goal, or for a DeLaN on the cylindrical
        displacement its first-order xyz equivalent (so e^T H e = v to first order)."""
        if getattr(self.model, "displacement", "xyz") == "xyz":
            return np.asarray(x, float) - np.asarray(x_goal, float)
        if (point := self._point_metric(x, x_goal)) is not None:
            return point.error(x, x_goal)
        with torch.inference_mode():
            e = self.model.error(torch.as_tensor(np.asarray(x), dtype=torch.float64),
                                 torch.as_tensor(np.asarray(x_goal), dtype=torch.float64))
        return e.numpy()


class ExactCost:
    """The ground-truth solver itself (slow: one multi-start program per pair)."""

    name = "exact"
    units = "rad"

    def __init__(self, robot: Robot, starts: int = 4):
        from drake_pickplace.ground_truth.arc_length import ArcLengthSolver

        self.solver = ArcLengthSolver(robot, starts=starts)

    def arc_length(self, x_i, x_j) -> np.ndarray:
        x_i, x_j = np.atleast_2d(x_i), np.atleast_2d(x_j)
        out = np.empty(len(x_i))
        for k, (a, b) in enumerate(zip(x_i, x_j)):
            if np.allclose(a, b):
                out[k] = 0.0
                continue
            result = self.solver.solve_pair(a, b)
            if not result.success:
                raise ValueError(f"exact arc length from {a.tolist()} to {b.tolist()} failed: "
                                 f"{result.status}")
            out[k] = result.arc_length
        return out

    def cost_matrix(self, points) -> np.ndarray:
        points = np.asarray(points, float)
        P = len(points)
        i, j = np.triu_indices(P, k=1)
        upper = self.arc_length(points[i], points[j])  # the ground truth is symmetric
        C = np.zeros((P, P))
        C[i, j] = upper
        C[j, i] = upper
        return C

    def metric(self, x, x_goal) -> np.ndarray:
        raise ValueError("the exact cost has no metric H (use delan)")


class ShiftedCost:
    """A cost evaluated at positions moved by a constant ``shift`` (m): e.g. a cell's network,
    learned on tool-centre-point positions with the hand down, queried at flange positions
    (:func:`flange_to_tcp_shift`)."""

    def __init__(self, cost, shift):
        self.cost, self.shift = cost, np.asarray(shift, float)
        self.name, self.units = cost.name, cost.units

    def arc_length(self, x_i, x_j) -> np.ndarray:
        return self.cost.arc_length(np.asarray(x_i) + self.shift, np.asarray(x_j) + self.shift)

    def cost_matrix(self, points) -> np.ndarray:
        return self.cost.cost_matrix(np.asarray(points, float) + self.shift)

    def metric(self, x, x_goal) -> np.ndarray:
        return self.cost.metric(np.asarray(x) + self.shift, np.asarray(x_goal) + self.shift)

    def error(self, x, x_goal) -> np.ndarray:
        return self.cost.error(np.asarray(x) + self.shift, np.asarray(x_goal) + self.shift)


def flange_to_tcp_shift(robot: Robot) -> np.ndarray:
    """The tool centre point minus the flange position while the hand points down (world -z):
    the TCP offset along the hand's axis, downwards (a lateral offset turns with the hand's yaw
    and is left out)."""
    return np.array([0.0, 0.0, -float(robot.X_ET[2, 3])])


def get_cost(robot: str, kind: str, checkpoint=None, cell: str | None = None):
    """The edge cost ``kind`` for ``robot``: the network ``checkpoint``, or the one
    :func:`~drake_pickplace.learning.checkpoints.find_network` finds (given files, the user's
    models folders, then the shipped one). ``cell``: a work cell's name, for the network
    trained on its collision-free arc lengths
    (:func:`~drake_pickplace.learning.checkpoints.find_cell_network`); only networks have one."""
    if kind not in COSTS:
        raise ValueError(f"unknown cost {kind!r}; choose one of {', '.join(COSTS)}")
    if cell is not None and kind not in NETWORKS:
        raise ValueError(f"cost {kind!r} has no per-cell variant; a cell's cost is one of "
                         f"{', '.join(NETWORKS)}")
    if kind == "euclidean":
        return EuclideanCost()
    if kind == "exact":
        return ExactCost(get_robot(robot))
    return NetworkCost.load(robot, kind, checkpoint, cell)


def get_cell_cost(cell, kind: str = "delan", checkpoint=None):
    """The learned cost ``kind`` of the work cell ``cell`` (a :class:`~drake_pickplace.cells.Cell`,
    a shipped cell's name or a cell file): its own network, trained on its collision-free arc
    lengths (positions are the tool centre point's, hand down)."""
    from drake_pickplace.cells import Cell, load_cell

    cell = cell if isinstance(cell, Cell) else load_cell(cell)
    return get_cost(cell.robot, kind, checkpoint, cell=cell.value_cell)


def evaluate_query(robot: str, kind: str, query_path, out, checkpoint=None,
                   cell: str | None = None) -> tuple[int, str]:
    """The ``value`` command: ``kind``'s arc length of the pairs of the .npz ``query_path``
    (``x_start``, ``x_goal``: (N, 3), m) written with them to ``out`` as ``value``; (N, units).
    Errors name the file and the array."""
    from drake_base.atomic_io import save_npz

    try:
        with np.load(query_path) as f:
            query = {name: f[name] for name in f.files}
    except FileNotFoundError:
        raise ValueError(f"--query {query_path!r} does not exist") from None
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"--query {query_path!r} is not a readable npz: {e}") from None
    for key in ("x_start", "x_goal"):
        if key not in query:
            raise ValueError(f"--query {query_path!r} lacks the array {key!r}")
        if query[key].ndim != 2 or query[key].shape[1] != 3:
            raise ValueError(f"--query {query_path!r}: {key} must be (N, 3), "
                             f"got {query[key].shape}")
        if not np.all(np.isfinite(query[key])):
            raise ValueError(f"--query {query_path!r}: {key} holds non-finite numbers")
    if len(query["x_start"]) != len(query["x_goal"]):
        raise ValueError(f"--query {query_path!r}: x_start and x_goal differ in length")
    cost = get_cost(robot, kind, checkpoint, cell)
    query["value"] = cost.arc_length(query["x_start"], query["x_goal"])
    save_npz(out, **query)
    return len(query["value"]), cost.units
