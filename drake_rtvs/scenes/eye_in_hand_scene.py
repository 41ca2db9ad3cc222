"""Writes an eye-in-hand scene for any arm (``drake-rtvs make-eye-in-hand-scene``).

The goal configuration is given, or found from a look-at point: the configuration nearest the
robot's nominal one whose camera (mounted at X_FC on the flange) sits ``height`` above the point
looking straight down (Drake's ``InverseKinematics`` from seeded starts). The start configuration
moves the camera by ``distance`` along a seeded random direction and turns it by ``angle_deg``
about a seeded random axis (damped least squares on the camera's 6-D Jacobian, inside the joint
limits); an arm that cannot make that exact move gets the nearest it can, and the scene's
description gives the displacement it has. The scene is a textured desk under the look-at point
with a few boxes on it, a floor and a wall, like the shipped desk scenes; the textures are copied
beside the scene file (``textures/``), so the folder moves as a whole.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_base.atomic_io import save_text
from drake_base.cli_options import option
from drake_base.cli_support import finite_float, nonnegative_float, positive_float
from drake_base.robots import Robot, get_robot, known_robots
from drake_rtvs.se3 import pose_error, pose_from_xyz_rpy, rotation_about

#: The textures of the desk, the floor, the wall and the boxes (shipped ones, copied).
DESK_TEXTURES = {"desk": "ihc", "floor": "gravel", "wall": "astronaut",
                 "boxes": ("coffee", "chelsea", "rocket")}


@dataclass
class EyeInHandSceneConfig:
    """An eye-in-hand scene to write (the ``make-eye-in-hand-scene`` command's flags)."""

    robot: str = option(help="a robot from models/robots.yaml or --robots-file",
                        choices=known_robots)
    out: str = option(help="scene YAML file to write (its textures go beside it, in textures/)")
    q_goal: list[float] | None = option(None, help="the goal configuration (rad); or --look-at",
                                        type=finite_float, metavar="Q")
    look_at: list[float] | None = option(
        None, help="the point the goal camera looks straight down at (m, world); or --q-goal",
        type=finite_float, metavar="X")
    height: float = option(0.35, help="the goal camera's height above the look-at point (with "
                                      "--q-goal: the distance along its axis to the desk)",
                           unit="m", type=positive_float)
    distance: float = option(0.05, help="the start camera's distance from the goal camera",
                             unit="m", type=nonnegative_float)
    angle_deg: float = option(6.0, help="the start camera's rotation from the goal camera",
                              unit="deg", type=nonnegative_float)
    camera_xyz: list[float] = option(help="the camera's position in the flange frame (X_FC)",
                                     unit="m", type=finite_float, metavar="X",
                                     default_factory=lambda: [0.05, 0.0, 0.04])
    camera_rpy_deg: list[float] = option(
        help="the camera's roll, pitch, yaw in the flange frame (X_FC; the camera looks along "
             "its +z)", unit="deg", type=finite_float, metavar="A",
        default_factory=lambda: [0.0, 0.0, 0.0])
    seed: int = option(0, help="seed of the start's direction and the IK starts")
    description: str = field(default="")

    def X_FC(self) -> np.ndarray:
        return pose_from_xyz_rpy(self.camera_xyz, self.camera_rpy_deg)

    def validate(self, robot: Robot) -> None:
        """Clear errors naming the flag, before any work."""
        if (self.q_goal is None) == (self.look_at is None):
            raise ValueError("give exactly one of --q-goal and --look-at")
        if self.q_goal is not None:
            if len(self.q_goal) != robot.num_positions:
                raise ValueError(f"--q-goal has {len(self.q_goal)} values, {robot.name} has "
                                 f"{robot.num_positions} joints")
            if not robot.within_limits(self.q_goal):
                raise ValueError(f"--q-goal is outside {robot.name}'s joint limits")
        if self.look_at is not None and len(self.look_at) != 3:
            raise ValueError("--look-at takes 3 values (x, y, z)")
        for name in ("camera_xyz", "camera_rpy_deg"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"--{name.replace('_', '-')} takes 3 values")


def look_down_configuration(robot: Robot, X_FC: np.ndarray, look_at, height: float,
                            seed: int = 0, starts: int = 24, cone_deg: float = 2.0
                            ) -> np.ndarray:
    """The configuration nearest ``robot.nominal_q`` among seeded IK solutions whose camera is
    ``height`` above ``look_at`` (within 1 mm) with its axis within ``cone_deg`` of straight
    down; a ``ValueError`` when none is found."""
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant, flange = robot.plant, robot.end_effector_frame()
    target = np.asarray(look_at, float) + [0.0, 0.0, height]
    rng = np.random.default_rng(seed)
    best, best_distance = None, np.inf
    for k in range(starts):
        ik = InverseKinematics(plant)
        ik.AddPositionConstraint(flange, X_FC[:3, 3], plant.world_frame(), target - 1e-3,
                                 target + 1e-3)
        ik.AddAngleBetweenVectorsConstraint(plant.world_frame(), np.array([0.0, 0.0, -1.0]),
                                            flange, X_FC[:3, 2], 0.0, np.deg2rad(cone_deg))
        q0 = robot.nominal_q if k == 0 else robot.random_configurations(1, rng)[0]
        prog = ik.get_mutable_prog()
        prog.AddQuadraticErrorCost(np.eye(robot.num_positions) * 1e-3, robot.nominal_q, ik.q())
        result = Solve(prog, q0)
        if not result.is_success():
            continue
        q = np.clip(result.GetSolution(ik.q()), robot.position_lower, robot.position_upper)
        distance = float(np.linalg.norm(q - robot.nominal_q))
        if distance < best_distance:
            best, best_distance = q, distance
    if best is None:
        raise ValueError(f"no configuration of {robot.name} puts the camera {height} m above "
                         f"{np.round(target - [0, 0, height], 3).tolist()} looking down: "
                         "choose another --look-at or --height, or give --q-goal")
    return best


def displaced_configuration(robot: Robot, X_FC: np.ndarray, q_goal, distance: float,
                            angle_deg: float, seed: int = 0, iterations: int = 200
                            ) -> np.ndarray:
    """A start configuration whose camera is ``distance`` from the goal camera along a seeded
    random direction and turned ``angle_deg`` about a seeded random axis, or as near that pose
    as the arm gets (damped least squares on the camera Jacobian, inside the limits)."""
    from drake_rtvs.eye_in_hand import camera_kinematics

    camera = camera_kinematics(robot.name, X_FC)
    rng = np.random.default_rng([seed, 1])
    direction, axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    X_goal = camera.pose(q_goal)
    X_target = X_goal.copy()
    X_target[:3, 3] += distance * direction
    X_target[:3, :3] = rotation_about(axis, np.deg2rad(angle_deg)) @ X_goal[:3, :3]
    q = np.array(q_goal, float)
    for _ in range(iterations):
        X, J = camera.pose_and_jacobian(q)
        R_err = X_target[:3, :3] @ X[:3, :3].T
        angle = np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1.0, 1.0))
        w = np.zeros(3) if angle < 1e-9 else angle / (2 * np.sin(angle)) * np.array(
            [R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]])
        error = np.r_[0.3 * w, X_target[:3, 3] - X[:3, 3]]  # rad weighed as 0.3 m
        Jw = np.vstack([0.3 * J[:3], J[3:]])
        if np.linalg.norm(error) < 1e-6:
            break
        step = Jw.T @ np.linalg.solve(Jw @ Jw.T + 1e-4 * np.eye(6), error)
        q = np.clip(q + step, robot.position_lower, robot.position_upper)
    return q


def desk_objects(look_at) -> list[dict]:
    """The desk under ``look_at`` (its top at the point's height), three boxes on it, a floor
    0.8 m below and a wall 0.8 m beyond it (+x)."""
    x, y, z = (float(v) for v in look_at)
    t = DESK_TEXTURES
    boxes = [((0.1, 0.1, 0.12), (0.08, 0.1), 20.0), ((0.14, 0.09, 0.06), (-0.1, -0.06), 0.0),
             ((0.07, 0.07, 0.16), (0.09, -0.12), 0.0)]
    objects = [
        {"box": [1.2, 1.6, 0.04], "xyz": [x, y, z - 0.02], "texture": t["desk"]},
        {"box": [6.0, 6.0, 0.05], "xyz": [x, y, z - 0.8], "texture": t["floor"]},
        {"box": [0.05, 4.0, 2.5], "xyz": [x + 0.8, y, z + 0.4], "texture": t["wall"]},
    ]
    for (size, (dx, dy), yaw), texture in zip(boxes, t["boxes"]):
        objects.append({"box": list(size), "xyz": [x + dx, y + dy, z + size[2] / 2],
                        "rpy_deg": [0, 0, yaw], "texture": texture})
    return objects


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def write_eye_in_hand_scene(config: EyeInHandSceneConfig) -> tuple[Path, dict]:
    """Writes the scene of ``config`` and its textures; (the scene file, its numbers: the goal
    and start configurations, the look-at point, the start's displacement in m and deg)."""
    from drake_rtvs.eye_in_hand import camera_kinematics
    from drake_rtvs.scenes.scene import TEXTURES_DIR

    robot = get_robot(config.robot)
    config.validate(robot)
    X_FC = config.X_FC()
    if config.q_goal is not None:
        q_goal = np.asarray(config.q_goal, float)
        X_goal = camera_kinematics(robot.name, X_FC).pose(q_goal)
        look_at = X_goal[:3, 3] + config.height * X_goal[:3, 2]
    else:
        look_at = np.asarray(config.look_at, float)
        q_goal = look_down_configuration(robot, X_FC, look_at, config.height, config.seed)
    q_initial = displaced_configuration(robot, X_FC, q_goal, config.distance,
                                        config.angle_deg, config.seed)
    camera = camera_kinematics(robot.name, X_FC)
    moved_m, turned_deg = pose_error(camera.pose(q_initial), camera.pose(q_goal))
    out = Path(config.out)
    (out.parent / "textures").mkdir(parents=True, exist_ok=True)
    objects = desk_objects(look_at)
    for obj in objects:
        name = f"{obj['texture']}.png"
        shutil.copyfile(TEXTURES_DIR / name, out.parent / "textures" / name)
        obj["texture"] = f"textures/{name}"
    description = config.description or (
        f"{robot.name}, wrist camera over a desk: a {100 * moved_m:.1f} cm, "
        f"{turned_deg:.1f}-degree move.")
    lines = [f"# {description}",
             "# Written by `drake-rtvs make-eye-in-hand-scene`; textures from scikit-image's "
             "sample data.",
             f"description: {description!r}",
             "camera: {width: 512, height: 384, fov_y_deg: 73.7}",
             f"robot: {{name: {robot.name}, q_initial: {_fmt(q_initial)}, q_goal: "
             f"{_fmt(q_goal)},",
             f"        camera: {{xyz: {_fmt(config.camera_xyz)}, rpy_deg: "
             f"{_fmt(config.camera_rpy_deg)}}}}}",
             "objects:"]
    for obj in objects:
        lines.append(f"  - {{box: {_fmt(obj['box'])}, xyz: {_fmt(obj['xyz'])}, rpy_deg: "
                     f"{_fmt(obj.get('rpy_deg', [0, 0, 0]))}, texture: {obj['texture']}}}")
    save_text(out, "\n".join(lines) + "\n")
    return out, {"q_goal": q_goal.tolist(), "q_initial": q_initial.tolist(),
                 "look_at": look_at.tolist(), "distance_m": moved_m, "angle_deg": turned_deg}
