"""Drake systems of the servo loop: the camera's kinematics (free-flying, or on an arm's flange)
and the visual-servo controller.

Everything a run changes lives in the Context: the camera pose, the held twist, the step record
and the status are discrete state, the control law (its network, optimiser and previous image) is
abstract state, and the actuation noise comes from a ``RandomSource`` seeded through the context.
Two contexts of one diagram share nothing.
"""

from __future__ import annotations

import copy
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from drake_rtvs.eye_in_hand import (
    ARM_EVENTS,
    LIMIT_MARGIN,
    SINGULAR_TOLERANCE,
    ArmOptions,
    CameraOnArm,
    limit_margin,
)
from drake_rtvs.perception.flow import rgb
from drake_rtvs.perception.photometric import (
    ServoStatus,
    divergence_motion_reference,
    divergence_reason,
    grew_at_limit,
    limit_update,
    photometric_error,
    progress_update,
    run_status,
    settle_update,
)
from drake_rtvs.scenes.scene_builder import free_body_positions
from drake_rtvs.se3 import apply_twist

#: Entries of the controller's ``step_record`` output, in order.
RECORD_FIELDS = ("step", "photometric_error", "initial_error", "t_control", "t_flow", "loss",
                 "status", "motion_px", "initial_motion_px", "lost_steps", "reference_error",
                 "stall_steps", "reference_motion_px", "motion_stall_steps", "best_error",
                 "best_motion_px", "steps_since_progress", "stop_reason", "limit_steps",
                 "limit_error", "limit_motion_px", "t_worker", "initial_motion_from_pose")


class NoisyTwistInput:
    """The ``twist`` and optional ``noise`` input ports of a system moved by a commanded twist:
    :meth:`Eval` gives twist + sigma n (n a unit Gaussian 6-vector, e.g. from a
    ``RandomSource``; zero while the noise port is unconnected)."""

    def __init__(self, system: LeafSystem, sigma: float):
        self.sigma = float(sigma)
        self.twist = system.DeclareVectorInputPort("twist", 6)
        self.noise = system.DeclareVectorInputPort("noise", 6)

    def Eval(self, context) -> np.ndarray:
        twist = self.twist.Eval(context).copy()
        if self.sigma > 0 and self.noise.HasValue(context):
            twist += self.sigma * self.noise.Eval(context)
        return twist


class CameraKinematics(LeafSystem):
    """Moves the free camera body: X_WC <- X_WC exp((twist + sigma n) dt) once per period (at
    mid-period, after the controller's tick); ``noise`` n is a unit Gaussian 6-vector, e.g. from
    a ``RandomSource`` (left unconnected, it is zero).

    .. pydrake_system::

        name: CameraKinematics
        input_ports:
        - twist
        - noise (optional)
        output_ports:
        - positions
        - X_WC
    """

    def __init__(self, *, X_WC0: np.ndarray, dt: float, noise_sigma: float = 0.0):
        super().__init__()
        self._dt = dt
        self._twist = NoisyTwistInput(self, noise_sigma)
        state = self.DeclareDiscreteState(np.asarray(X_WC0, float).ravel())
        self.DeclarePeriodicDiscreteUpdateEvent(dt, dt / 2, self._update)
        self.DeclareVectorOutputPort("positions", 7, self._calc_positions,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("X_WC", state)

    def _update(self, context, discrete_state):
        X = context.get_discrete_state_vector().CopyToVector().reshape(4, 4)
        X_new = apply_twist(X, self._twist.Eval(context), self._dt)
        # Re-orthonormalise to keep the rotation exact over thousands of steps.
        u, _, vt = np.linalg.svd(X_new[:3, :3])
        X_new[:3, :3] = u @ vt
        discrete_state.get_mutable_vector().SetFromVector(X_new.ravel())

    def _calc_positions(self, context, output):
        X = context.get_discrete_state_vector().CopyToVector().reshape(4, 4)
        output.SetFromVector(free_body_positions(X))


class ArmKinematics(LeafSystem):
    """A velocity-controlled arm carrying the camera: once per period (at mid-period, after the
    controller's tick) the camera twist (+ sigma n, as in :class:`CameraKinematics`) becomes
    joint velocities by :meth:`CameraOnArm.step` (Drake's ``DoDifferentialInverseKinematics``
    under the position, velocity and acceleration limits, shaped by ``options``, an
    :class:`ArmOptions`) and q <- q + v dt.

    ``events`` counts the steps at a joint limit, near a singular configuration, with the twist
    scaled down, and refused by the solver (:data:`ARM_EVENTS`), and ends with the smallest
    Jacobian singular value met; ``margins`` is the latest step's [distance of the nearest
    joint to its limit (rad), the Jacobian's smallest singular value], for the controller.

    .. pydrake_system::

        name: ArmKinematics
        input_ports:
        - twist
        - noise (optional)
        output_ports:
        - positions
        - X_WC
        - q
        - events
        - margins
    """

    def __init__(self, *, camera: CameraOnArm, q0: np.ndarray, dt: float,
                 noise_sigma: float = 0.0, options: ArmOptions | None = None):
        super().__init__()
        self._camera = camera
        self._dt = dt
        self._options = options or ArmOptions()
        n = camera.robot.num_positions
        q0 = np.asarray(q0, float)
        if q0.shape != (n,):
            raise ValueError(f"q0 has shape {q0.shape}; {camera.robot.name} has {n} joints")
        self._twist = NoisyTwistInput(self, noise_sigma)
        self._q = self.DeclareDiscreteState(q0)
        self._v = self.DeclareDiscreteState(n)
        self._events = self.DeclareDiscreteState(np.r_[np.zeros(len(ARM_EVENTS)), np.inf])
        J = camera.pose_and_jacobian(q0)[1]
        self._margins = self.DeclareDiscreteState(np.array([
            limit_margin(q0, camera.robot), np.linalg.svd(J, compute_uv=False)[-1]]))
        self.DeclarePeriodicDiscreteUpdateEvent(dt, dt / 2, self._update)
        self.DeclareStateOutputPort("positions", self._q)
        self.DeclareVectorOutputPort("X_WC", 16, self._calc_pose,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("q", self._q)
        self.DeclareStateOutputPort("events", self._events)
        self.DeclareStateOutputPort("margins", self._margins)

    def _update(self, context, discrete_state):
        twist = self._twist.Eval(context)
        q = context.get_discrete_state(self._q).value()
        v = context.get_discrete_state(self._v).value()
        step = self._camera.step(q, v, twist, self._dt, self._options)
        events = context.get_discrete_state(self._events).value().copy()
        events[:-1] += step.events
        events[-1] = min(events[-1], step.sigma_min)
        discrete_state.get_mutable_vector(self._q).SetFromVector(step.q_next)
        discrete_state.get_mutable_vector(self._v).SetFromVector(step.v)
        discrete_state.get_mutable_vector(self._events).SetFromVector(events)
        discrete_state.get_mutable_vector(self._margins).SetFromVector(
            [step.limit_margin, step.sigma_min])

    def _calc_pose(self, context, output):
        output.SetFromVector(self._camera.pose(context.get_discrete_state(self._q).value())
                             .ravel())


class VisualServoController(LeafSystem):
    """A control law (e.g. RTVS) on the camera image; holds its twist between control ticks.

    .. pydrake_system::

        name: VisualServoController
        input_ports:
        - color_image
        - depth_image (used only by oracle-depth laws)
        - arm_margins (optional: an ArmKinematics' margins)
        output_ports:
        - twist
        - step_record
        - status

    At each tick it computes the photometric error to the goal image and, while the run is
    ``RUNNING`` (not converged, diverged or out of budget; see :func:`run_status`, converged
    waits ``settle_steps`` without improvement; with ``flow_converged_px`` > 0 the law's image
    motion to the goal below it, settled the same way, converges too), the law's velocity in
    [-1, 1]^6 (diverged, too, once neither the photometric error nor the image motion has
    improved for ``stall_steps`` steps, when > 0; ``stop_reason`` in the record says why),
    scaled by ``velocity_scale`` to the twist (m/s, rad/s). ``step_record`` holds the latest
    step's figures (:data:`RECORD_FIELDS`), for a ``VectorLogSink``; ``status`` is the
    :class:`ServoStatus` as a number. With ``arm_margins`` connected (eye-in-hand) the
    controller sees the arm's joint-limit and singularity margins: a run whose arm is held at a
    limit (a joint within ``LIMIT_MARGIN`` of it, or the Jacobian near-singular) for
    ``limit_stop_steps`` (> 0) while the error grows is diverged
    (:func:`~drake_rtvs.perception.photometric.grew_at_limit`).

    ``law`` is a prototype: each context holds its own deep copy in abstract state, which the
    tick advances in place (the law's network and previous image are too large to copy twice a
    step, as a functional update would). ``perturbation`` (an ``ImagePerturbation``, held the
    same way) perturbs each camera image before the controller sees it: the photometric error
    and the law both get the perturbed image.
    """

    def __init__(self, *, law, goal_image: np.ndarray, dt: float, velocity_scale: np.ndarray,
                 max_steps: int, width: int, height: int, settle_steps: int = 0,
                 perturbation=None, flow_converged_px: float = 0.0, stall_steps: int = 0,
                 limit_stop_steps: int = 0):
        super().__init__()
        self._goal = rgb(goal_image)
        self._limit_stop_steps = limit_stop_steps
        self._settle_steps = settle_steps
        self._flow_converged_px = flow_converged_px
        self._stall_steps = stall_steps
        self._scale = np.asarray(velocity_scale, float)
        self._max_steps = max_steps
        self._uses_depth = law.options.depth == "true"
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(width, height)))
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(width, height)))
        self._arm = self.DeclareVectorInputPort("arm_margins", 2)
        self._twist_index = self.DeclareDiscreteState(6)
        self._record_index = self.DeclareDiscreteState(len(RECORD_FIELDS))
        self._law_index = self.DeclareAbstractState(AbstractValue.Make(copy.deepcopy(law)))
        self._perturbation_index = None if perturbation is None else self.DeclareAbstractState(
            AbstractValue.Make(copy.deepcopy(perturbation)))
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)
        self.DeclareStateOutputPort("twist", self._twist_index)
        self.DeclareStateOutputPort("step_record", self._record_index)
        self.DeclareVectorOutputPort("status", 1, self._calc_status,
                                     prerequisites_of_calc={self.xd_ticket()})

    def law(self, context):
        """The control law of this context (its state after the latest tick)."""
        return context.get_abstract_state(self._law_index).get_value()

    def status(self, context) -> ServoStatus:
        record = context.get_discrete_state(self._record_index).value()
        return ServoStatus(int(record[RECORD_FIELDS.index("status")]))

    def _calc_status(self, context, output):
        output.SetAtIndex(0, float(self.status(context)))

    def _update(self, context, discrete_state):
        twist = discrete_state.get_mutable_vector(self._twist_index)
        record = discrete_state.get_mutable_vector(self._record_index)
        if self.status(context) != ServoStatus.RUNNING:
            twist.SetFromVector(np.zeros(6))
            return
        old = dict(zip(RECORD_FIELDS, context.get_discrete_state(self._record_index).value()))
        image = rgb(self._color.Eval(context).data)  # a copy: the cache is reused
        if self._perturbation_index is not None:  # (the camera's: part of the rendering)
            image = context.get_abstract_state(self._perturbation_index).get_value()(image)
        start = time.perf_counter()  # the step's computation, after its rendering
        error = photometric_error(image, self._goal)
        step = int(old["step"]) + 1
        first = step == 1
        initial = error if first else float(old["initial_error"])
        reference, stall = settle_update(error, np.nan if first else old["reference_error"],
                                         int(old["stall_steps"]))
        motion_reference, motion_stall = settle_update(  # (no motion measured before step 1)
            np.nan if first else old["motion_px"],
            np.nan if first else old["reference_motion_px"],
            int(old["motion_stall_steps"]), threshold=self._flow_converged_px)
        best_error, best_motion, since = progress_update(
            error, np.nan if first else old["motion_px"],
            np.nan if first else old["best_error"], np.nan if first else old["best_motion_px"],
            0 if first else int(old["steps_since_progress"]))
        at_limit = False
        if self._arm.HasValue(context):
            margin, sigma_min = self._arm.Eval(context)
            at_limit = bool(margin < LIMIT_MARGIN or sigma_min < SINGULAR_TOLERANCE)
        limit_steps, limit_error, limit_motion = limit_update(
            at_limit, error, old["motion_px"], 0 if first else int(old["limit_steps"]),
            old["limit_error"], old["limit_motion_px"])
        progress = dict(lost_steps=int(old["lost_steps"]),
                        motion=np.nan if first else old["motion_px"],
                        initial_motion=old["initial_motion_px"], since_progress=since,
                        stall_limit=self._stall_steps,
                        limit_grew=grew_at_limit(limit_steps, self._limit_stop_steps, error,
                                                 old["motion_px"], limit_error, limit_motion))
        status = run_status(error, initial, step, self._max_steps, stall=stall,
                            settle_steps=self._settle_steps,
                            flow_converged_px=self._flow_converged_px,
                            motion_stall=motion_stall, **progress)
        reason = divergence_reason(error, initial, step, **progress) \
            if status == ServoStatus.DIVERGED else 0
        values = dict(old, step=step, photometric_error=error, initial_error=initial,
                      t_control=0.0, t_flow=0.0, t_worker=0.0, loss=np.nan,
                      status=float(status),
                      reference_error=reference, stall_steps=stall,
                      reference_motion_px=motion_reference, motion_stall_steps=motion_stall,
                      best_error=best_error, best_motion_px=best_motion,
                      steps_since_progress=since, stop_reason=reason,
                      limit_steps=limit_steps, limit_error=limit_error,
                      limit_motion_px=limit_motion)
        if status != ServoStatus.RUNNING:
            twist.SetFromVector(np.zeros(6))
        else:
            depth = np.array(self._depth.Eval(context).data[..., 0]) if self._uses_depth else None
            v, info = self.law(context)(image, depth)
            twist.SetFromVector(np.clip(v, -1.0, 1.0) * self._scale)
            values.update({key: info[key] for key in ("t_flow", "loss")},
                          t_worker=info.get("t_worker", 0.0))
            # t_control: the rest of the step (the law's control, the photometric error), so
            # t_flow + t_control is all of the step but the rendering (and the perturbation of
            # the rendered image, which models the camera)
            values["t_control"] = max(time.perf_counter() - start - info["t_flow"],
                                      info["t_control"])
            motion = float(info.get("motion_px", np.nan))
            reference, from_pose = divergence_motion_reference(
                np.nan if first else old["initial_motion_px"],
                bool(old["initial_motion_from_pose"]), motion,
                bool(info.get("motion_from_pose", False)))
            values.update(motion_px=motion, initial_motion_px=reference,
                          initial_motion_from_pose=float(from_pose),
                          lost_steps=old["lost_steps"] + 1 if info.get("lost") else 0)
        record.SetFromVector(np.array([values[key] for key in RECORD_FIELDS], float))
        wait_for_worker = getattr(self.law(context), "wait_for_worker", None)
        if status == ServoStatus.RUNNING and wait_for_worker is not None:
            # (outside the step's time: the worker's period, before the next image renders)
            wait_for_worker()
