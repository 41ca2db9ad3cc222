"""The PyBullet IK baseline: ``calculateInverseKinematics`` along a straight Cartesian line.

PyBullet runs headless (DIRECT). Its null-space IK gets the robot's official joint limits (the
same limits every executor's plan is held to; PyBullet's own Panda model has looser ones), the
current configuration as rest pose, and is re-seeded from the current configuration each step.
"""

from __future__ import annotations

import numpy as np

from drake_base.packages import resolve_package_url
from drake_base.robots import Robot
from drake_pickplace.execution.legs import ExecutionError

CARTESIAN_STEP = 0.01  # m between successive IK targets on the line


class PybulletIk:
    def __init__(self, robot: Robot):
        import pybullet
        import pybullet_data

        self.robot = robot
        self._p = pybullet
        self._client = pybullet.connect(pybullet.DIRECT)
        model = robot.config.pybullet_model or robot.config.model_url
        if model.startswith("pybullet_data:"):
            path = f"{pybullet_data.getDataPath()}/{model.split(':', 1)[1]}"
        else:
            path = str(resolve_package_url(model))
        self._body = pybullet.loadURDF(path, useFixedBase=True, physicsClientId=self._client)
        movable, link = [], None
        for j in range(pybullet.getNumJoints(self._body, physicsClientId=self._client)):
            info = pybullet.getJointInfo(self._body, j, physicsClientId=self._client)
            if info[2] != pybullet.JOINT_FIXED:
                movable.append((j, info[1].decode(), info[8], info[9]))
            if info[12].decode() == robot.config.end_effector_frame:
                link = j
        if link is None:
            raise ValueError(f"PyBullet model {path} has no link "
                             f"{robot.config.end_effector_frame!r}")
        self._link = link
        names = [m[1] for m in movable]
        missing = [n for n in robot.joint_names if n not in names]
        if missing:
            raise ValueError(f"PyBullet model {path} lacks joints {missing}")
        self._arm = [names.index(n) for n in robot.joint_names]  # arm joints among movable
        self._joint_ids = [m[0] for m in movable]
        lower = np.array([m[2] for m in movable], float)
        upper = np.array([m[3] for m in movable], float)
        lower[self._arm] = robot.position_lower
        upper[self._arm] = robot.position_upper
        self._lower, self._upper = lower, upper

    def __del__(self):
        try:
            self._p.disconnect(self._client)
        except Exception:  # noqa: BLE001 - already gone at interpreter exit
            pass

    def _set(self, q_all: np.ndarray) -> None:
        for j, value in zip(self._joint_ids, q_all):
            self._p.resetJointState(self._body, j, float(value), physicsClientId=self._client)

    def ik(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        q_all = np.clip(np.zeros(len(self._joint_ids)), self._lower, self._upper)
        q_all[self._arm] = q
        self._set(q_all)
        sol = self._p.calculateInverseKinematics(
            self._body, self._link, [float(v) for v in target],
            lowerLimits=self._lower.tolist(), upperLimits=self._upper.tolist(),
            jointRanges=(self._upper - self._lower).tolist(), restPoses=q_all.tolist(),
            maxNumIterations=200, residualThreshold=1e-6, physicsClientId=self._client)
        out = np.asarray(sol, float)[self._arm]
        return np.clip(out, self.robot.position_lower, self.robot.position_upper)

    def execute(self, q0, targets, tolerance: float, max_refinements: int = 50):
        robot = self.robot
        legs, q = [], np.asarray(q0, float)
        for k, x in enumerate(targets):
            x = np.asarray(x, float)
            start = robot.fk(q)
            count = max(1, int(np.ceil(np.linalg.norm(x - start) / CARTESIAN_STEP)))
            path = [q.copy()]
            for s in np.linspace(0, 1, count + 1)[1:]:
                q = self.ik(q, (1 - s) * start + s * x)
                path.append(q.copy())
            for _ in range(max_refinements):
                if np.linalg.norm(robot.fk(q) - x) <= tolerance:
                    break
                q = self.ik(q, x)
                path.append(q.copy())
            else:
                raise ExecutionError(k, f"PyBullet IK did not reach {np.round(x, 4).tolist()}")
            legs.append(np.array(path))
        return legs
