"""Generates the shipped benchmark scenes in ``models/scenes/`` (``drake-rtvs make-scenes``).

Room-like scenes textured with real photographs and textures that scikit-image ships
(nothing is downloaded), with geometry at several depths, spanning easy to hard start-goal pairs
(overlap, texture, rotation, translation), the far ones at the thesis's distances. Camera poses
look along +x (rpy [-90, 0, -90]); roll -90 - a tilts the view down by a degrees, yaw -90 + b
turns it left by b degrees.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from drake_base.atomic_io import save_text

TEXTURES = {
    "astronaut": "astronaut", "chelsea": "chelsea", "coffee": "coffee", "rocket": "rocket",
    "ihc": "immunohistochemistry",
    "brick": "brick", "grass": "grass", "gravel": "gravel", "camera": "camera", "moon": "moon",
    "coins": "coins",
}


def _write_textures(folder: Path) -> None:
    import skimage.data

    folder.mkdir(parents=True, exist_ok=True)
    for name, loader in TEXTURES.items():
        image = getattr(skimage.data, loader)()
        if image.ndim == 2:
            image = np.stack([image] * 3, axis=-1)
        image = image[..., :3]
        scale = 512 / max(image.shape[:2])
        if scale < 1:
            image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(folder / f"{name}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))


def room_objects(back: str, left: str, right: str, floor: str, depth: float = 6.0,
                 width: float = 6.0, height: float = 3.0,
                 ceiling: str = "textures/moon.png") -> list[dict]:
    """Floor, ceiling and three walls of a room in front of the camera (x forward), in this
    order: the floor's top at z = 0, the back wall ``depth`` ahead."""
    half = width / 2
    return [
        {"box": [depth + 2, width, 0.05], "xyz": [depth / 2, 0, -0.025], "texture": floor},
        {"box": [depth + 2, width, 0.05], "xyz": [depth / 2, 0, height], "texture": ceiling},
        {"box": [0.05, width, height], "xyz": [depth, 0, height / 2], "texture": back},
        {"box": [depth + 2, 0.05, height], "xyz": [depth / 2, half, height / 2],
         "texture": left},
        {"box": [depth + 2, 0.05, height], "xyz": [depth / 2, -half, height / 2],
         "texture": right},
    ]


def _box(size, xyz, texture, yaw=0.0) -> dict:
    return {"box": list(size), "xyz": list(xyz), "rpy_deg": [0, 0, yaw],
            "texture": f"textures/{texture}.png"}


def camera_pose(xyz, tilt=0.0, turn=0.0, roll=0.0) -> dict:
    """A camera looking along +x, tilted down by ``tilt`` and turned left by ``turn``
    (degrees), as a scene file's pose."""
    return {"xyz": [float(v) for v in xyz], "rpy_deg": [-90.0 - tilt, roll, -90.0 + turn]}


T = "textures/{}.png".format

SCENES = {
    "gallery_easy": dict(
        description="Photo wall and two boxes; a short, mostly translational move.",
        objects=room_objects(T("astronaut"), T("brick"), T("brick"), T("gravel"))
        + [_box([0.6, 0.6, 0.9], [3.2, 0.8, 0.45], "coffee"),
           _box([0.5, 0.5, 0.5], [4.0, -1.0, 0.25], "chelsea", 20)],
        initial=camera_pose([0.6, 0.25, 1.3], 8, 4), goal=camera_pose([0.9, 0.0, 1.4], 10, 0)),
    "photo_wall": dict(
        description="A flat textured back wall: low parallax, moderate translation.",
        objects=room_objects(T("ihc"), T("gravel"), T("gravel"), T("grass")),
        initial=camera_pose([0.3, 0.5, 1.2], 5, 8), goal=camera_pose([1.0, 0.1, 1.5], 8, -2)),
    "boxes_depth": dict(
        description="Boxes at 1.5 to 4 m in front of a photo wall: strong depth variation.",
        objects=room_objects(T("rocket"), T("brick"), T("ihc"), T("gravel"))
        + [_box([0.5, 0.5, 1.0], [2.0, 0.6, 0.5], "astronaut", 15),
           _box([0.6, 0.6, 0.6], [2.8, -0.7, 0.3], "coffee", -10),
           _box([0.8, 0.4, 1.4], [4.0, 0.2, 0.7], "chelsea")],
        initial=camera_pose([0.2, -0.4, 1.1], 10, -6), goal=camera_pose([1.0, 0.3, 1.3], 12, 6)),
    "lounge": dict(
        description="A furnished room; translation and rotation about the vertical axis.",
        objects=room_objects(T("coffee"), T("astronaut"), T("chelsea"), T("gravel"))
        + [_box([1.6, 0.8, 0.45], [3.5, 0.0, 0.225], "ihc"),
           _box([0.4, 0.4, 1.8], [4.6, 1.8, 0.9], "rocket"),
           _box([0.5, 0.5, 0.8], [2.6, -1.6, 0.4], "chelsea", 30)],
        initial=camera_pose([0.0, 0.6, 1.4], 12, 12), goal=camera_pose([1.2, -0.2, 1.2], 8, -5)),
    "corridor": dict(
        description="A long room seen down its length: a large forward translation.",
        objects=room_objects(T("astronaut"), T("coins"), T("camera"), T("grass"), depth=8.0)
        + [_box([0.5, 0.5, 1.2], [5.0, 1.5, 0.6], "coffee"),
           _box([0.5, 0.5, 1.2], [5.0, -1.5, 0.6], "rocket")],
        initial=camera_pose([0.0, 0.3, 1.5], 5, 6), goal=camera_pose([1.8, -0.2, 1.3], 6, -8)),
    "rotation_heavy": dict(
        description="Mostly rotation: the view turns by about 30 degrees.",
        objects=room_objects(T("rocket"), T("chelsea"), T("coffee"), T("gravel"))
        + [_box([0.6, 0.6, 0.9], [3.0, 1.2, 0.45], "astronaut"),
           _box([0.6, 0.6, 0.9], [3.0, -1.2, 0.45], "rocket")],
        initial=camera_pose([0.5, 0.2, 1.3], 15, 18, 5), goal=camera_pose([0.8, 0.0, 1.4], 5, -8)),
    "low_texture": dict(
        description="Grey, repetitive textures (brick, gravel, grass): weak, ambiguous flow.",
        objects=room_objects(T("brick"), T("gravel"), T("grass"), T("gravel"))
        + [_box([0.7, 0.7, 0.7], [3.0, 0.5, 0.35], "camera"),
           _box([0.6, 0.6, 1.0], [3.8, -0.9, 0.5], "coins")],
        initial=camera_pose([0.2, 0.5, 1.2], 6, 10), goal=camera_pose([1.2, 0.0, 1.35], 10, -3)),
    "far_overlap": dict(
        description="The hardest: large translation and rotation, partial overlap at start.",
        objects=room_objects(T("ihc"), T("astronaut"), T("rocket"), T("gravel"))
        + [_box([0.8, 0.8, 0.8], [3.2, 0.0, 0.4], "coffee", 25),
           _box([0.5, 0.5, 1.5], [4.2, 1.4, 0.75], "chelsea")],
        initial=camera_pose([0.0, -0.7, 1.5], 4, -14), goal=camera_pose([1.6, 0.5, 1.2], 12, 10)),
    # The far starts (thesis Table 3.3 averages 1.66 m / 21.4 deg; DFVS reports 3 m / 40 deg).
    "gallery_far": dict(
        description="The gallery from across the room: 3 m and a 35-degree turn.",
        objects=room_objects(T("astronaut"), T("coffee"), T("rocket"), T("gravel"))
        + [_box([0.6, 0.6, 0.9], [3.2, 0.8, 0.45], "chelsea"),
           _box([0.5, 0.5, 0.5], [4.0, -1.0, 0.25], "ihc", 20)],
        initial=camera_pose([-0.6, 1.4, 1.6], 4, -28), goal=camera_pose([2.0, -0.3, 1.3], 12, 5)),
    "corner_turn": dict(
        description="Into a corner: a 2.3 m move and a 40-degree turn toward the side wall.",
        objects=room_objects(T("rocket"), T("chelsea"), T("astronaut"), T("grass"))
        + [_box([0.7, 0.7, 1.2], [4.3, 1.6, 0.6], "coffee", 10),
           _box([0.5, 0.5, 0.7], [3.0, 2.0, 0.35], "ihc")],
        initial=camera_pose([0.0, -1.2, 1.4], 6, 5), goal=camera_pose([1.8, 0.2, 1.3], 12, 42)),
    "wide_sweep": dict(
        description="Across the room: 2.6 m sideways with a 30-degree turn back to the centre.",
        objects=room_objects(T("coffee"), T("ihc"), T("astronaut"), T("gravel"))
        + [_box([0.8, 0.5, 1.0], [3.6, 0.0, 0.5], "rocket"),
           _box([0.5, 0.5, 1.4], [4.4, -1.6, 0.7], "chelsea", -15)],
        initial=camera_pose([0.6, 1.9, 1.5], 8, -18), goal=camera_pose([1.2, -0.6, 1.2], 14, 16)),
    "hall_approach": dict(
        description="Down a long hall: 3.2 m forward with a 28-degree turn and a tilt.",
        objects=room_objects(T("chelsea"), T("rocket"), T("coffee"), T("grass"), depth=8.0)
        + [_box([0.6, 0.6, 1.0], [5.5, 1.2, 0.5], "astronaut"),
           _box([0.6, 0.6, 0.6], [4.5, -1.4, 0.3], "ihc", 30)],
        initial=camera_pose([-0.4, 0.8, 1.6], 2, -14), goal=camera_pose([2.8, -0.3, 1.2], 15, 12)),
}


# --- eye-in-hand: a camera on the flange above a desk in front of the arm ----------------------
#: The wrist camera's pose in the flange frame (X_FC): beside the flange axis, looking along it.
WRIST_CAMERA = {"xyz": [0.05, 0.0, 0.04], "rpy_deg": [0.0, 0.0, 0.0]}
#: The start-goal range every eye-in-hand scene must fall in (m, degrees).
EYE_IN_HAND_RANGE = ((0.03, 0.3), (10.0, 30.0))
D = "../textures/{}".format


def _desk(top: str, wall: str, items) -> list[dict]:
    """A desk top at z = 0 in front of the arm's base, the floor below, a wall behind it, and
    textured boxes (size, x, y, texture, yaw) standing on the desk."""
    objects = [
        {"box": [1.2, 1.6, 0.04], "xyz": [0.6, 0.0, -0.02], "texture": D(f"{top}.png")},
        {"box": [6.0, 6.0, 0.05], "xyz": [0.0, 0.0, -0.8], "texture": D("gravel.png")},
        {"box": [0.05, 4.0, 2.5], "xyz": [1.4, 0.0, 0.4], "texture": D(f"{wall}.png")},
    ]
    for size, x, y, texture, yaw in items:
        objects.append({"box": list(size), "xyz": [x, y, size[2] / 2], "rpy_deg": [0, 0, yaw],
                        "texture": D(f"{texture}.png")})
    return objects


_PI = float(np.pi)
EYE_IN_HAND_SCENES = {
    "desk_panda_front": dict(
        description="Panda, wrist camera over a desk: a 13 cm, 22-degree move.",
        robot="panda", q_goal=[0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.785],
        q_initial=[0.12, -0.5, 0.1, -2.35, 0.05, 1.75, 0.65],
        objects=_desk("ihc", "astronaut", [([0.15, 0.15, 0.2], 0.45, 0.15, "coffee", 0),
                                           ([0.2, 0.12, 0.08], 0.55, -0.15, "chelsea", 15),
                                           ([0.1, 0.1, 0.3], 0.75, 0.05, "rocket", 0)])),
    "desk_panda_side": dict(
        description="Panda, an oblique view across the desk to its left: 17 cm, 17 degrees.",
        robot="panda", q_goal=[0.5, -0.1, 0.0, -1.9, 0.0, 2.2, 1.2],
        q_initial=[0.15, -0.35, 0.1, -2.2, -0.15, 2.1, 1.0],
        objects=_desk("coffee", "rocket", [([0.2, 0.2, 0.15], 0.6, 0.35, "astronaut", 20),
                                           ([0.12, 0.12, 0.25], 0.8, 0.1, "ihc", 0),
                                           ([0.25, 0.1, 0.1], 0.45, 0.5, "chelsea", -10)])),
    "desk_panda_close": dict(
        description="Panda, close over small objects: 10 cm, 14 degrees.",
        robot="panda", q_goal=[-0.2, -0.2, 0.0, -2.4, 0.0, 2.3, 0.6],
        q_initial=[-0.12, -0.22, 0.08, -2.45, 0.1, 2.1, 0.75],
        objects=_desk("chelsea", "coffee", [([0.1, 0.1, 0.12], 0.5, -0.1, "rocket", 30),
                                            ([0.12, 0.08, 0.06], 0.6, -0.25, "astronaut", 0),
                                            ([0.08, 0.08, 0.16], 0.4, -0.22, "ihc", 0)])),
    "desk_panda_limit": dict(
        description="Panda, starting 0.05 rad from joint 7's limit: 10 cm, 15 degrees.",
        robot="panda", q_goal=[0.0, 0.1, 0.0, -1.6, 0.0, 1.9, 2.45],
        q_initial=[0.1, 0.2, 0.05, -1.45, 0.0, 1.8, 2.85],
        objects=_desk("ihc", "chelsea", [([0.18, 0.18, 0.18], 0.65, 0.1, "coffee", 10),
                                         ([0.1, 0.2, 0.1], 0.8, -0.15, "astronaut", 0),
                                         ([0.12, 0.12, 0.3], 0.95, 0.2, "rocket", 0)])),
    "desk_ur5e_front": dict(
        description="UR5e, wrist camera over a desk: 5 cm, a 23-degree turn.",
        robot="ur5e", q_goal=[_PI, -1.9, 1.9, -1.7, -1.571, 0.0],
        q_initial=[_PI - 0.15, -1.8, 1.75, -1.5, -1.45, 0.2],
        objects=_desk("coffee", "astronaut", [([0.15, 0.15, 0.2], 0.4, 0.2, "ihc", 0),
                                              ([0.2, 0.12, 0.08], 0.35, -0.1, "chelsea", 25),
                                              ([0.1, 0.1, 0.25], 0.55, 0.0, "rocket", 0)])),
    "desk_ur5e_side": dict(
        description="UR5e, over the desk's left half: a 23 cm, 19-degree move.",
        robot="ur5e", q_goal=[_PI + 0.5, -1.5, 1.6, -1.9, -1.571, 0.0],
        q_initial=[_PI + 0.15, -1.7, 1.55, -1.45, -1.75, -0.25],
        objects=_desk("ihc", "rocket", [([0.2, 0.2, 0.15], 0.45, 0.35, "astronaut", 15),
                                        ([0.12, 0.12, 0.2], 0.55, 0.2, "coffee", 0),
                                        ([0.25, 0.1, 0.1], 0.35, 0.5, "chelsea", -20)])),
    "desk_ur5e_close": dict(
        description="UR5e, close over small objects: 6 cm, 13 degrees.",
        robot="ur5e", q_goal=[_PI - 0.3, -2.0, 2.1, -1.9, -1.571, 0.3],
        q_initial=[_PI - 0.25, -2.05, 2.1, -1.7, -1.45, 0.45],
        objects=_desk("chelsea", "ihc", [([0.1, 0.1, 0.12], 0.4, -0.05, "rocket", 30),
                                         ([0.12, 0.08, 0.06], 0.45, -0.2, "astronaut", 0),
                                         ([0.08, 0.08, 0.16], 0.3, -0.15, "coffee", 0)])),
    "desk_ur5e_limit": dict(
        description="UR5e, starting 0.06 rad from the wrist's limit: 10 cm, 15 degrees.",
        robot="ur5e", q_goal=[_PI, -1.5, 1.2, -1.3, -1.571, 5.9],
        q_initial=[_PI + 0.15, -1.6, 1.3, -1.5, -1.5, 6.22],
        objects=_desk("ihc", "coffee", [([0.18, 0.18, 0.18], 0.55, 0.15, "chelsea", 10),
                                        ([0.1, 0.2, 0.1], 0.65, -0.05, "astronaut", 0),
                                        ([0.12, 0.12, 0.3], 0.8, 0.2, "rocket", 0)])),
}


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def scene_yaml(scene: dict, command: str = "drake-rtvs make-scenes",
               sources: str = "scikit-image's sample data") -> str:
    """A scene file's text from a scene dictionary (``description``, ``objects`` and either
    ``initial`` and ``goal`` poses or an eye-in-hand ``robot``), naming the ``command`` that
    wrote it and its textures' ``sources``."""
    lines = [f"# {scene['description']}",
             f"# Generated by `{command}`; textures from {sources}.",
             f"description: {scene['description']!r}",
             "camera: {width: 512, height: 384, fov_y_deg: 73.7}"]
    if "robot" in scene:
        cam = scene.get("camera", WRIST_CAMERA)
        lines += [f"robot: {{name: {scene['robot']}, q_initial: {_vec(scene['q_initial'])}, "
                  f"q_goal: {_vec(scene['q_goal'])},",
                  f"        camera: {{xyz: {_vec(cam['xyz'])}, rpy_deg: {_vec(cam['rpy_deg'])}}}}}"]
    else:
        lines += [f"initial_pose: {{xyz: {_vec(scene['initial']['xyz'])}, "
                  f"rpy_deg: {_vec(scene['initial']['rpy_deg'])}}}",
                  f"goal_pose: {{xyz: {_vec(scene['goal']['xyz'])}, "
                  f"rpy_deg: {_vec(scene['goal']['rpy_deg'])}}}"]
    lines.append("objects:")
    for obj in scene["objects"]:
        rpy = obj.get("rpy_deg", [0, 0, 0])
        lines.append(f"  - {{box: {_vec(obj['box'])}, xyz: {_vec(obj['xyz'])}, "
                     f"rpy_deg: {_vec(rpy)}, texture: {obj['texture']}}}")
    return "\n".join(lines) + "\n"


def _check_eye_in_hand(path: Path) -> None:
    """Fails when a generated eye-in-hand scene's start lies outside EYE_IN_HAND_RANGE."""
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.se3 import pose_error

    scene = load_scene(str(path))
    t, r = pose_error(scene.X_WC_initial, scene.X_WC_goal)
    (t_lo, t_hi), (r_lo, r_hi) = EYE_IN_HAND_RANGE
    if not (t_lo <= t <= t_hi and r_lo <= r <= r_hi):
        raise ValueError(f"{path}: start {t:.3f} m / {r:.1f} deg from the goal, outside "
                         f"{t_lo}-{t_hi} m / {r_lo}-{r_hi} deg")


def make_scenes(folder: Path) -> list[Path]:
    """Writes the textures, the free-camera scenes into ``folder`` and the eye-in-hand scenes
    into ``folder/eye_in_hand``."""
    _write_textures(folder / "textures")
    paths = []
    for name, scene in SCENES.items():
        path = folder / f"{name}.yaml"
        save_text(path, scene_yaml(scene))
        paths.append(path)
    for name, scene in EYE_IN_HAND_SCENES.items():
        path = folder / "eye_in_hand" / f"{name}.yaml"
        save_text(path, scene_yaml(scene))
        _check_eye_in_hand(path)
        paths.append(path)
    return paths
