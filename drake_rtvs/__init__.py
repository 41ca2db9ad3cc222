"""RTVS: real-time flow-based visual servoing in Drake (the thesis's chapter 3).

Public API (stable; each name loads its module on first use)::

    from drake_rtvs import (
        load_scene, shipped_scenes, Scene,
        ServoOptions, ServoRun, run_servo, render_at, SceneRenderer, build_servo_diagram,
        CameraKinematics, VisualServoController,     # Drake systems
        ArmKinematics, CameraOnArm, camera_kinematics,  # eye-in-hand: the camera on an arm
        CONTROLLER_NAMES, CONVERGED, ServoStatus,
        write_run_html,                              # Meshcat replay of a run
        write_run_video, compose_frame,              # video of the camera's view
    )
"""

from drake_base._lazy import lazy_api

_API = {
    "load_scene": "drake_rtvs.scenes.scene",
    "shipped_scenes": "drake_rtvs.scenes.scene",
    "Scene": "drake_rtvs.scenes.scene",
    "ServoOptions": "drake_rtvs.servo",
    "ServoRun": "drake_rtvs.servo",
    "run_servo": "drake_rtvs.servo",
    "render_at": "drake_rtvs.servo",
    "build_servo_diagram": "drake_rtvs.servo",
    "CameraKinematics": "drake_rtvs.systems",
    "VisualServoController": "drake_rtvs.systems",
    "ArmKinematics": "drake_rtvs.systems",
    "CameraOnArm": "drake_rtvs.eye_in_hand",
    "camera_kinematics": "drake_rtvs.eye_in_hand",
    "CONTROLLER_NAMES": "drake_rtvs.control.registry",
    "CONVERGED": "drake_rtvs.perception.photometric",
    "ServoStatus": "drake_rtvs.perception.photometric",
    "write_run_html": "drake_rtvs.reports.replay",
    "write_run_video": "drake_rtvs.reports.video",
    "compose_frame": "drake_rtvs.reports.video",
    "SceneRenderer": "drake_rtvs.scenes.scene_builder",
}
__all__ = sorted(_API)
__getattr__, __dir__ = lazy_api(__name__, _API)
