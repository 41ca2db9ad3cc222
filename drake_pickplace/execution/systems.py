"""Drake systems wrapping the learned value function and the metric-IK controller."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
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


class _LegSlot:
    """A controller's abstract state: the leg it steps (None before the first tick)."""

    def __init__(self):
        self.leg = None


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

    Every ``dt`` it steps a :class:`~drake_pickplace.execution.metric_ik.MetricIkLeg` (the object
    the benchmark's executor steps, kept in this Context as abstract state) with the metric H
    read from ``metric`` (9 entries, e.g. a :class:`ValueFunction`'s output fed with this
    system's ``flange_position``), and the error it weighs from ``error`` when connected
    (flange position - goal otherwise), and stores the joint velocity as its discrete state. A
    leg that stalls recovers on the line to the goal's nearest IK solution, as the benchmark's
    legs do (``recovery=False``: it leans towards the Gauss-Newton step instead); unlike the
    planner, the controller cannot drop a stalled part, so it finishes from where it stalled. A
    new leg starts when ``goal`` changes, or when the flange has left the tolerance of a reached
    goal; the command is zero once a leg is over. No direct feedthrough from the inputs to
    ``commanded_velocity``, so the loop through the value function is not algebraic.

    ``options`` (:class:`~drake_pickplace.execution.metric_ik.MetricIkOptions`) default to those
    of ``settings`` (:class:`~drake_pickplace.execution.legs.ExecutorSettings`, whose
    ``ik_starts`` and ``seed`` also seed the recovery's IK solutions). With ``clearance`` (a
    cell's :class:`~drake_pickplace.cell_collisions.CellClearance`) every step keeps the
    velocity dampers and the recovery heads only for collision-free IK solutions: the
    collision-aware executor of a cell plan.
    """

    def __init__(self, robot, options=None, *, settings=None, recovery: bool = True,
                 clearance=None):
        from drake_pickplace.execution.legs import ExecutorSettings
        from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep
        from drake_pickplace.ik.solutions import ik_solutions_for

        super().__init__()
        settings = settings or ExecutorSettings()
        self._robot = robot
        self._step = MetricIkStep(robot, options or MetricIkOptions.from_settings(settings),
                                  clearance)

        def solutions(goal):
            found = ik_solutions_for(robot, goal, settings)
            if clearance is None or not len(found):
                return found
            return found[[clearance.collision_free(q) for q in found]]

        self._ik_solutions = solutions if recovery else None
        n = robot.num_positions
        self._q = self.DeclareVectorInputPort("measured_position", n)
        self._goal = self.DeclareVectorInputPort("goal", 3)
        self._metric = self.DeclareVectorInputPort("metric", 9)
        self._error = self.DeclareVectorInputPort("error", 3)
        self._velocity_index = self.DeclareDiscreteState(n)
        self._leg_index = self.DeclareAbstractState(AbstractValue.Make(_LegSlot()))
        self.DeclarePeriodicDiscreteUpdateEvent(self._step.options.dt, 0.0, self._update)
        self.DeclareStateOutputPort("commanded_velocity", self._velocity_index)
        self.DeclareVectorOutputPort("flange_position", 3, self._calc_flange,
                                     prerequisites_of_calc={self._q.ticket()})

    def leg(self, context):
        """The :class:`~drake_pickplace.execution.metric_ik.MetricIkLeg` of this context (after
        its latest tick; None before the first)."""
        return context.get_abstract_state(self._leg_index).get_value().leg

    def _calc_flange(self, context, output):
        output.SetFromVector(self._robot.fk(self._q.Eval(context)))

    def _update(self, context, discrete_state):
        from drake_pickplace.execution.metric_ik import MetricIkLeg

        q = self._q.Eval(context)
        goal = np.array(self._goal.Eval(context))
        slot = context.get_abstract_state(self._leg_index).get_value()  # advanced in place
        leg = slot.leg
        tolerance = self._step.options.tolerance
        if (leg is None or not np.array_equal(leg.x_goal, goal)
                or (leg.done and leg.result.reached
                    and np.linalg.norm(self._robot.fk(q) - goal) > tolerance)):
            qd_now = context.get_discrete_state(self._velocity_index).CopyToVector()
            leg = slot.leg = MetricIkLeg(self._step, q, goal, qd_start=qd_now,
                                         ik_solutions=self._ik_solutions, rewind=False)

        def metric(x):
            return self._metric.Eval(context).reshape(3, 3)

        error = (lambda x: self._error.Eval(context)) if self._error.HasValue(context) else None
        qd = leg.velocity(q, metric, error)
        discrete_state.get_mutable_vector(self._velocity_index).SetFromVector(
            np.zeros_like(q) if qd is None else qd)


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

    Every ``dt`` it steps a :class:`~drake_pickplace.execution.value_ik.ValueIkLeg` (the object
    the benchmark's executor steps, kept in this Context as abstract state): toward the
    cost-to-go network's predicted nearest solution q*(q, goal) until the prediction is within
    ``handover`` rad (by default at the first update) or stops closing in, then the exact refine
    program once, warm-started at the prediction, and the line onto that solution; should the
    step budget run out first, the line to the exact nearest solution. With ``next_goal``
    connected when a leg starts, that solution is moved to where this leg plus the cost-to-go of
    the next goal is least (:func:`~drake_pickplace.execution.value_ik.lookahead_solution`). A
    new leg starts when ``goal`` changes (none while the flange is already within tolerance of
    it); the joint velocity is the discrete state, zero once a leg is over.
    """

    def __init__(self, robot, cost_to_go=None, settings=None, *, handover: float | None = None):
        from drake_pickplace.execution.legs import ExecutorSettings
        from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep
        from drake_pickplace.execution.value_ik import HANDOVER

        super().__init__()
        if cost_to_go is None:
            from drake_pickplace.learning.cost_to_go import get_cost_to_go

            cost_to_go = get_cost_to_go(robot.name)
        self._robot = robot
        self._cost_to_go = cost_to_go
        self._settings = settings or ExecutorSettings()
        self._handover = HANDOVER if handover is None else handover
        self._step = MetricIkStep(robot, MetricIkOptions.from_settings(self._settings))
        n = robot.num_positions
        self._q = self.DeclareVectorInputPort("measured_position", n)
        self._goal = self.DeclareVectorInputPort("goal", 3)
        self._next_goal = self.DeclareVectorInputPort("next_goal", 3)
        self._velocity_index = self.DeclareDiscreteState(n)
        self._leg_index = self.DeclareAbstractState(AbstractValue.Make(_LegSlot()))
        self.DeclarePeriodicDiscreteUpdateEvent(self._settings.dt, 0.0, self._update)
        self.DeclareStateOutputPort("commanded_velocity", self._velocity_index)

    def leg(self, context):
        """The :class:`~drake_pickplace.execution.value_ik.ValueIkLeg` of this context (after
        its latest tick; None before the first, or while no leg was needed)."""
        return context.get_abstract_state(self._leg_index).get_value().leg

    def _update(self, context, discrete_state):
        from drake_pickplace.execution.value_ik import ValueIkLeg

        q = self._q.Eval(context)
        goal = np.array(self._goal.Eval(context))
        slot = context.get_abstract_state(self._leg_index).get_value()  # advanced in place
        leg = slot.leg
        if leg is None or not np.array_equal(leg.x_goal, goal):
            if np.linalg.norm(self._robot.fk(q) - goal) <= self._settings.tolerance:
                slot.leg = None
                discrete_state.get_mutable_vector(self._velocity_index).SetZero()
                return
            ahead = (self._next_goal.Eval(context)[None] if self._next_goal.HasValue(context)
                     else None)
            leg = slot.leg = ValueIkLeg(self._step, self._cost_to_go, q, goal, self._settings,
                                        self._handover, ahead)
        qd = leg.velocity(q)
        discrete_state.get_mutable_vector(self._velocity_index).SetFromVector(
            np.zeros_like(q) if qd is None else qd)


def _arm_loop(builder, robot, controller, goal, q0):
    """The velocity-controlled arm (``joint_integrator``, from ``q0`` or the nominal
    configuration) and the constant ``goal`` around ``controller``; exports ``q``."""
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    integrator = builder.AddNamedSystem("joint_integrator", Integrator(robot.num_positions))
    integrator.set_default_integral_value(robot.nominal_q if q0 is None
                                          else np.asarray(q0, float))
    goal_source = builder.AddNamedSystem("goal", ConstantVectorSource(np.asarray(goal, float)))
    builder.Connect(controller.GetOutputPort("commanded_velocity"), integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), controller.GetInputPort("measured_position"))
    builder.Connect(goal_source.get_output_port(), controller.GetInputPort("goal"))
    builder.ExportOutput(integrator.get_output_port(), "q")
    return integrator, goal_source


def _add_visualizer(builder, robot, integrator, meshcat) -> None:
    from pydrake.geometry import MeshcatVisualizer, SceneGraph
    from pydrake.multibody.plant import MultibodyPlant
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


def build_metric_ik_diagram(robot, cost, goal: np.ndarray, *, q0: np.ndarray | None = None,
                            options=None, meshcat=None, settings=None):
    """The metric-IK loop as a Diagram: ``controller`` (:class:`MetricIKController`), ``value``
    (:class:`ValueFunction` feeding H), ``joint_integrator`` (a velocity-controlled arm starting
    at ``q0``, the robot's nominal configuration by default) and ``goal``; with ``meshcat``
    also ``scene_graph``, ``plant`` and a visualiser; ``options`` and ``settings`` as for
    :class:`MetricIKController` (the benchmark's executor settings by default, stall recovery
    included). Exported outputs: ``q`` (joint positions)
    and ``flange_position``; reach parts with ``GetSubsystemByName``."""
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    controller = builder.AddNamedSystem("controller", MetricIKController(robot, options,
                                                                      settings=settings))
    value = builder.AddNamedSystem("value", ValueFunction(cost))
    integrator, goal_source = _arm_loop(builder, robot, controller, goal, q0)
    builder.Connect(goal_source.get_output_port(), value.GetInputPort("goal"))
    builder.Connect(controller.GetOutputPort("flange_position"), value.GetInputPort("position"))
    builder.Connect(value.GetOutputPort("metric"), controller.GetInputPort("metric"))
    builder.Connect(value.GetOutputPort("error"), controller.GetInputPort("error"))
    builder.ExportOutput(controller.GetOutputPort("flange_position"), "flange_position")
    if meshcat is not None:
        _add_visualizer(builder, robot, integrator, meshcat)
    return builder.Build()


def build_cell_metric_ik_diagram(cell, goal: np.ndarray, *, q0: np.ndarray | None = None,
                                 settings=None, meshcat=None):
    """The collision-aware metric-IK loop in a work cell, as a Diagram: ``controller`` (a
    :class:`MetricIKController` keeping its distance to the cell's table, obstacles and
    standing objects), ``value`` (the DeLaN metric of the cell's robot), ``joint_integrator``
    (from ``q0``, the cell's start by default) and ``goal`` (a flange position); with
    ``meshcat``, the cell's plant (the arm, its gripper, the table, the obstacles, the objects
    at their picks) and a visualiser. Exported outputs: ``q`` and ``flange_position``."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_base.robots import get_robot
    from drake_pickplace.cell_collisions import CellClearance, CellCollisionModel
    from drake_pickplace.learning.value_functions import get_cost

    robot = get_robot(cell.robot)
    builder = DiagramBuilder()
    clearance = CellClearance(CellCollisionModel(cell))
    controller = builder.AddNamedSystem(
        "controller", MetricIKController(robot, settings=settings, clearance=clearance))
    value = builder.AddNamedSystem("value", ValueFunction(get_cost(robot.name, "delan")))
    integrator, goal_source = _arm_loop(builder, robot, controller, goal,
                                        cell.start_q if q0 is None else q0)
    builder.Connect(goal_source.get_output_port(), value.GetInputPort("goal"))
    builder.Connect(controller.GetOutputPort("flange_position"), value.GetInputPort("position"))
    builder.Connect(value.GetOutputPort("metric"), controller.GetInputPort("metric"))
    builder.Connect(value.GetOutputPort("error"), controller.GetInputPort("error"))
    builder.ExportOutput(controller.GetOutputPort("flange_position"), "flange_position")
    if meshcat is not None:
        _add_cell_visualizer(builder, cell, integrator, meshcat)
    return builder.Build()


def _add_cell_visualizer(builder, cell, integrator, meshcat) -> None:
    """The cell's plant, its arm's joints from ``integrator``, the rest (the gripper open, the
    objects at their picks) held, drawn in ``meshcat``."""
    from pydrake.geometry import MeshcatVisualizer, SceneGraph
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.primitives import ConstantVectorSource, Multiplexer
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    from drake_base.robots import get_robot
    from drake_pickplace.cell_scene import add_cell_to_plant, set_cell_state

    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.set_name("plant")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parts = add_cell_to_plant(cell, plant, scene_graph)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    robot = get_robot(cell.robot)
    set_cell_state(cell, plant, context, parts, cell.start_q, robot.config.gripper.open_positions,
                   [o.X_W_pick for o in cell.objects])
    n = robot.num_positions
    rest = plant.GetPositions(context)[n:]
    held = builder.AddNamedSystem("held_positions", ConstantVectorSource(rest))
    positions = builder.AddNamedSystem("cell_positions", Multiplexer([n, len(rest)]))
    builder.Connect(integrator.get_output_port(), positions.get_input_port(0))
    builder.Connect(held.get_output_port(), positions.get_input_port(1))
    to_pose = builder.AddNamedSystem("cell_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(positions.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)


def build_value_ik_diagram(robot, goal: np.ndarray, *, next_goal: np.ndarray | None = None,
                           q0: np.ndarray | None = None, cost_to_go=None, settings=None,
                           handover: float | None = None, meshcat=None):
    """The value-ik loop as a Diagram: ``controller`` (:class:`ValueIkController`, the shipped
    cost-to-go network of ``robot`` by default), ``joint_integrator`` (a velocity-controlled
    arm from ``q0``, the nominal configuration by default), ``goal`` and, with ``next_goal``,
    ``next_goal`` (the lookahead); with ``meshcat`` also a visualiser. Exported output: ``q``."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    controller = builder.AddNamedSystem(
        "controller", ValueIkController(robot, cost_to_go, settings, handover=handover))
    integrator, _ = _arm_loop(builder, robot, controller, goal, q0)
    if next_goal is not None:
        ahead = builder.AddNamedSystem("next_goal",
                                       ConstantVectorSource(np.asarray(next_goal, float)))
        builder.Connect(ahead.get_output_port(), controller.GetInputPort("next_goal"))
    if meshcat is not None:
        _add_visualizer(builder, robot, integrator, meshcat)
    return builder.Build()
