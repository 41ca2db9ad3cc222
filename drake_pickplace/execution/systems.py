"""Drake systems wrapping the learned value function and the metric-IK controller."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class ValueFunction(LeafSystem):
    """The learned arc-length value v(x, x_goal) and its metric H as a Drake system.

    .. pydrake_system::

        name: ValueFunction
        input_ports:
        - position
        - goal
        output_ports:
        - value
        - metric
        - error

    ``value`` is sqrt(v) (radians of joint travel); ``metric`` is H (3x3, row-major, 9 entries);
    ``error`` is the xyz error H weighs (position - goal, or the cylindrical DeLaN's equivalent).
    """

    def __init__(self, cost):
        """``cost``: a :class:`~drake_pickplace.learning.value_functions.NetworkCost`
        (DeLaN for H)."""
        super().__init__()
        self._cost = cost
        self._position = self.DeclareVectorInputPort("position", 3)
        self._goal = self.DeclareVectorInputPort("goal", 3)
        self.DeclareVectorOutputPort("value", 1, self._calc_value)
        self.DeclareVectorOutputPort("metric", 9, self._calc_metric)
        self.DeclareVectorOutputPort("error", 3, self._calc_error)

    def _inputs(self, context):
        return self._position.Eval(context), self._goal.Eval(context)

    def _calc_value(self, context, output: BasicVector):
        x, goal = self._inputs(context)
        output.SetFromVector(self._cost.arc_length(x[None], goal[None]))

    def _calc_metric(self, context, output: BasicVector):
        x, goal = self._inputs(context)
        output.SetFromVector(np.asarray(self._cost.metric(x, goal)).ravel())

    def _calc_error(self, context, output: BasicVector):
        x, goal = self._inputs(context)
        output.SetFromVector(np.asarray(self._cost.error(x, goal)))


class MetricIKController(LeafSystem):
    """The metric-IK executor as a controller: holds a joint-velocity command between ticks.

    .. pydrake_system::

        name: MetricIKController
        input_ports:
        - measured_position
        - goal
        - metric
        - error (optional)
        output_ports:
        - commanded_velocity
        - flange_position

    Every ``dt`` it solves one :class:`~drake_pickplace.execution.metric_ik.MetricIkStep` with the
    metric H
    read from ``metric`` (9 entries, e.g. a :class:`ValueFunction`'s output fed with this
    system's ``flange_position``), and the error it weighs from ``error`` when connected
    (flange position - goal otherwise), and stores the joint velocity as its discrete state; the
    command is zero once the flange is within tolerance of ``goal``. No direct feedthrough from
    the inputs to ``commanded_velocity``, so the loop through the value function is not algebraic.
    """

    def __init__(self, robot, options=None):
        from drake_pickplace.execution.metric_ik import MetricIkStep

        super().__init__()
        self._robot = robot
        self._step = MetricIkStep(robot, options)
        n = robot.num_positions
        self._q = self.DeclareVectorInputPort("measured_position", n)
        self._goal = self.DeclareVectorInputPort("goal", 3)
        self._metric = self.DeclareVectorInputPort("metric", 9)
        self._error = self.DeclareVectorInputPort("error", 3)
        state = self.DeclareDiscreteState(n)
        self.DeclarePeriodicDiscreteUpdateEvent(self._step.options.dt, 0.0, self._update)
        self.DeclareStateOutputPort("commanded_velocity", state)
        self.DeclareVectorOutputPort("flange_position", 3, self._calc_flange,
                                     prerequisites_of_calc={self._q.ticket()})

    def _calc_flange(self, context, output):
        output.SetFromVector(self._robot.fk(self._q.Eval(context)))

    def _update(self, context, discrete_state):
        q = self._q.Eval(context)
        goal = self._goal.Eval(context)
        qd_prev = context.get_discrete_state_vector().CopyToVector()
        if np.linalg.norm(self._robot.fk(q) - goal) <= self._step.options.tolerance:
            qd = np.zeros_like(q)
        else:
            H = self._metric.Eval(context).reshape(3, 3)
            error = self._error.Eval(context) if self._error.HasValue(context) else None
            qd = self._step.solve(q, qd_prev, goal, H, error=error)
        discrete_state.get_mutable_vector().SetFromVector(qd)


class ValueIkController(LeafSystem):
    """The ``value-ik`` executor as a controller (beyond the thesis).

    .. pydrake_system::

        name: ValueIkController
        input_ports:
        - measured_position
        - goal
        - next_goal (optional)
        output_ports:
        - commanded_velocity

    Every ``dt`` it moves toward the cost-to-go network's predicted nearest solution q*(q, goal)
    (:func:`~drake_pickplace.execution.value_ik.value_ik_velocity`); once the prediction is
    within ``HANDOVER`` rad (by default at the first update) it solves the exact refine program
    once, warm-started at the prediction, and heads for that solution
    (held in a second discrete state group: the solution, its goal and a flag). With
    ``next_goal`` connected, that solution is moved to where this leg plus the cost-to-go of the
    next goal is least (:func:`~drake_pickplace.execution.value_ik.lookahead_solution`). The joint
    velocity is the first discrete state group; zero once the flange is within tolerance of
    ``goal``.
    """

    def __init__(self, robot, cost_to_go=None, settings=None):
        from drake_pickplace.execution.legs import ExecutorSettings
        from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep

        super().__init__()
        if cost_to_go is None:
            from drake_pickplace.learning.cost_to_go import get_cost_to_go

            cost_to_go = get_cost_to_go(robot.name)
        self._robot = robot
        self._cost_to_go = cost_to_go
        self._settings = settings or ExecutorSettings()
        self._step = MetricIkStep(robot, MetricIkOptions(dt=self._settings.dt,
                                                         tolerance=self._settings.tolerance))
        n = robot.num_positions
        self._q = self.DeclareVectorInputPort("measured_position", n)
        self._goal = self.DeclareVectorInputPort("goal", 3)
        self._next_goal = self.DeclareVectorInputPort("next_goal", 3)
        velocity = self.DeclareDiscreteState(n)
        self.DeclareDiscreteState(n + 4)  # the corrected solution, its goal, whether it is set
        self.DeclarePeriodicDiscreteUpdateEvent(self._settings.dt, 0.0, self._update)
        self.DeclareStateOutputPort("commanded_velocity", velocity)

    def _update(self, context, discrete_state):
        from drake_pickplace.execution.value_ik import (
            HANDOVER,
            exact_solution,
            lookahead_solution,
            value_ik_velocity,
        )

        q = self._q.Eval(context)
        goal = self._goal.Eval(context)
        qd_prev = context.get_discrete_state(0).CopyToVector()
        held = context.get_discrete_state(1).CopyToVector()
        n = len(q)
        if np.linalg.norm(self._robot.fk(q) - goal) <= self._settings.tolerance:
            qd = np.zeros(n)
        elif held[-1] > 0.5 and np.array_equal(held[n:n + 3], goal):
            qd = self._step.joint_step(q, qd_prev, held[:n])
        else:
            qd, q_star = value_ik_velocity(self._step, self._cost_to_go, q, qd_prev, goal)
            if np.linalg.norm(q_star - q) <= HANDOVER:
                target, fallback = exact_solution(self._robot, q, goal, q_star, self._settings)
                if self._next_goal.HasValue(context) and not fallback:
                    targets = np.vstack([goal, self._next_goal.Eval(context)])
                    target, _ = lookahead_solution(self._robot, self._cost_to_go, q, targets,
                                                   target, self._settings)
                held = np.concatenate([target, goal, [1.0]])
                qd = self._step.joint_step(q, qd_prev, target)
        discrete_state.get_mutable_vector(0).SetFromVector(qd)
        discrete_state.get_mutable_vector(1).SetFromVector(held)


def build_metric_ik_diagram(robot, cost, goal: np.ndarray, *, q0: np.ndarray | None = None,
                            options=None, meshcat=None):
    """The metric-IK loop as a Diagram: ``controller`` (:class:`MetricIKController`), ``value``
    (:class:`ValueFunction` feeding H), ``joint_integrator`` (a velocity-controlled arm starting
    at ``q0``, the robot's nominal configuration by default) and ``goal``; with ``meshcat``
    also ``scene_graph``, ``plant`` and a visualiser. Exported outputs: ``q`` (joint positions)
    and ``flange_position``; reach parts with ``GetSubsystemByName``."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    builder = DiagramBuilder()
    controller = builder.AddNamedSystem("controller", MetricIKController(robot, options))
    value = builder.AddNamedSystem("value", ValueFunction(cost))
    integrator = builder.AddNamedSystem("joint_integrator", Integrator(robot.num_positions))
    integrator.set_default_integral_value(robot.nominal_q if q0 is None
                                          else np.asarray(q0, float))
    goal_source = builder.AddNamedSystem("goal", ConstantVectorSource(np.asarray(goal, float)))
    builder.Connect(controller.GetOutputPort("commanded_velocity"), integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), controller.GetInputPort("measured_position"))
    builder.Connect(goal_source.get_output_port(), controller.GetInputPort("goal"))
    builder.Connect(goal_source.get_output_port(), value.GetInputPort("goal"))
    builder.Connect(controller.GetOutputPort("flange_position"), value.GetInputPort("position"))
    builder.Connect(value.GetOutputPort("metric"), controller.GetInputPort("metric"))
    builder.Connect(value.GetOutputPort("error"), controller.GetInputPort("error"))
    builder.ExportOutput(integrator.get_output_port(), "q")
    builder.ExportOutput(controller.GetOutputPort("flange_position"), "flange_position")
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, SceneGraph
        from pydrake.systems.rendering import MultibodyPositionToGeometryPose

        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        plant = MultibodyPlant(0.0)
        plant.set_name("plant")
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        robot.add_to_plant(plant, scene_graph)
        plant.Finalize()
        to_pose = builder.AddNamedSystem("arm_pose", MultibodyPositionToGeometryPose(plant))
        builder.Connect(integrator.get_output_port(), to_pose.get_input_port())
        builder.Connect(to_pose.get_output_port(),
                        scene_graph.get_source_pose_port(plant.get_source_id()))
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    return builder.Build()
