# The robots every command knows by name. Add an entry to support another fixed-base arm:
# model_url (a URDF/SDFormat file, package:// URLs allowed), the frame welded to the world, the
# end-effector (flange) frame whose origin is the controlled point, and a nominal configuration.
# Position, velocity and acceleration limits are read from the model file. Optional:
# task_box {lower: [x, y, z], upper: [x, y, z]} (m, world), the robot's own box of flange
# positions (`--box robot`; default: a box derived from the arm's reach), and pybullet_model.
# A user's robots file (DRAKE_PLANNING_ROBOTS=FILE or --robots-file FILE) has the same form; a
# relative model_url there is read from that file's folder.
robots:
  - name: panda
    model_url: package://drake_models/franka_description/urdf/panda_arm.urdf
    base_frame: panda_link0
    end_effector_frame: panda_link8
    nominal_q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    pybullet_model: pybullet_data:franka_panda/panda.urdf
    task_box: {lower: [-0.8, -0.3, 0.2], upper: [0.8, 0.3, 0.8]}   # the method's seed box
    gripper: {model_url: package://drake_models/franka_description/urdf/hand.urdf,
              base_frame: panda_hand, rpy_deg: [0, 0, -45], tcp_xyz: [0, 0, 0.1034],
              open_positions: [0.04, 0.04], closed_positions: [0.0, 0.0]}
  - name: ur5e
    model_url: package://drake_planning_models/ur5e.urdf
    base_frame: base_link
    end_effector_frame: tool0
    nominal_q: [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
    task_box: {lower: [-0.8, -0.3, 0.2], upper: [0.8, 0.3, 0.8]}   # the method's seed box
    # a parallel gripper of primitives: `python -m drake_base.gripper_urdf --out models/ur5e_gripper.urdf`
    gripper: {model_url: package://drake_planning_models/ur5e_gripper.urdf,
              base_frame: gripper_base, tcp_xyz: [0, 0, 0.11],
              open_positions: [0.04, 0.04], closed_positions: [0.0, 0.0]}
