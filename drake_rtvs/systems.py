"""Drake systems of the servo loop: the camera's kinematics and the visual-servo controller."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from drake_rtvs.perception.photometric import photometric_error, run_status
from drake_rtvs.scenes.scene_builder import free_body_positions
from drake_rtvs.se3 import apply_twist


class CameraKinematics(LeafSystem):
    """Moves the free camera body: X_WC <- X_WC exp(twist dt) once per period (at mid-period,
    after the controller's tick), with optional Gaussian actuation noise on the twist.

    .. pydrake_system::

        name: CameraKinematics
        input_ports:
        - twist
        output_ports:
        - positions
        - X_WC
    """

    def __init__(self, X_WC0: np.ndarray, dt: float, noise: float = 0.0, seed: int = 0):
        super().__init__()
        self._dt = dt
        self._noise = noise
        self._rng = np.random.default_rng(seed)
        self._twist = self.DeclareVectorInputPort("twist", 6)
        state = self.DeclareDiscreteState(np.asarray(X_WC0, float).ravel())
        self.DeclarePeriodicDiscreteUpdateEvent(dt, dt / 2, self._update)
        self.DeclareVectorOutputPort("positions", 7, self._calc_positions,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("X_WC", state)

    def _update(self, context, discrete_state):
        X = context.get_discrete_state_vector().CopyToVector().reshape(4, 4)
        twist = self._twist.Eval(context).copy()
        if self._noise > 0:
            twist += self._rng.normal(0.0, self._noise, 6)
        X_new = apply_twist(X, twist, self._dt)
        # Re-orthonormalise to keep the rotation exact over thousands of steps.
        u, _, vt = np.linalg.svd(X_new[:3, :3])
        X_new[:3, :3] = u @ vt
        discrete_state.get_mutable_vector().SetFromVector(X_new.ravel())

    def _calc_positions(self, context, output):
        X = context.get_discrete_state_vector().CopyToVector().reshape(4, 4)
        output.SetFromVector(free_body_positions(X))


class VisualServoController(LeafSystem):
    """A control law (e.g. RTVS) on the camera image; holds its twist between control ticks.

    .. pydrake_system::

        name: VisualServoController
        input_ports:
        - color_image
        - depth_image (used only by oracle-depth laws)
        output_ports:
        - twist

    At each tick it computes the photometric error to the goal image and, until the run is
    ``converged``, ``diverged`` or out of ``budget``, the law's velocity in [-1, 1]^6, scaled by
    ``velocity_scale`` to the twist (m/s, rad/s). It logs per-step figures in ``log``.
    """

    def __init__(self, law, goal_image: np.ndarray, dt: float, velocity_scale: np.ndarray,
                 max_steps: int, width: int, height: int):
        super().__init__()
        self._law = law
        self._goal = goal_image
        self._scale = np.asarray(velocity_scale, float)
        self._max_steps = max_steps
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(width, height)))
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(width, height)))
        state = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)
        self.DeclareStateOutputPort("twist", state)
        self.log = {"photometric_error": [], "velocity": [], "t_control": [], "t_flow": [],
                    "loss": []}
        self.status: str | None = None

    def _update(self, context, discrete_state):
        if self.status is not None:
            discrete_state.get_mutable_vector().SetFromVector(np.zeros(6))
            return
        image = np.array(self._color.Eval(context).data[..., :3])  # a copy: the cache is reused
        log = self.log
        log["photometric_error"].append(photometric_error(image, self._goal))
        self.status = run_status(log["photometric_error"], self._max_steps)
        if self.status is not None:
            discrete_state.get_mutable_vector().SetFromVector(np.zeros(6))
            return
        depth = None
        if self._law.options.depth == "true":
            depth = np.array(self._depth.Eval(context).data[..., 0])
        v, info = self._law(image, depth)
        twist = np.clip(v, -1.0, 1.0) * self._scale
        log["velocity"].append(twist)
        for key in ("t_control", "t_flow", "loss"):
            log[key].append(info[key])
        discrete_state.get_mutable_vector().SetFromVector(twist)
