"""Random textured rooms for held-out evaluation (``drake-rtvs make-rooms``).

The shipped scenes were looked at while the loop was built; a method fitted to them shows it
only on scenes it has never seen. Each room here is drawn from a seed: its size, its boxes, its
goal camera and its textures, none of which the shipped scenes use (scikit-image's sample
images that they leave out, and band-limited noise through random colour ramps drawn per
surface; now and then a nearly plain surface, as a sky or a painted wall). The start is one of
the random-start protocol's (:func:`~drake_rtvs.reports.protocol.sample_starts`), so the file is
an ordinary scene: ``servo``, ``benchmark`` and ``protocol`` take it as they take the shipped ones.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import cv2
import numpy as np

from drake_base.atomic_io import save_text

#: scikit-image sample images the shipped scenes do not use (``make_scenes.TEXTURES``), by the
#: file name they get.
HELD_OUT_PHOTOS = {"cell": "cell", "clock": "clock", "colorwheel": "colorwheel",
                   "hubble": "hubble_deep_field", "page": "page", "retina": "retina",
                   "text": "text", "blobs": "binary_blobs", "logo": "logo"}
#: Arguments of a photo's loader: ``binary_blobs`` draws its blobs at random unless seeded.
PHOTO_ARGUMENTS = {"blobs": {"rng": 0}}
#: Texture side (px) of a written texture.
TEXTURE_SIZE = 512


@dataclasses.dataclass(frozen=True)
class RoomRanges:
    """What a random room is drawn from (metres, degrees; uniform in each range)."""

    depth_m: tuple[float, float] = (5.0, 9.0)
    width_m: tuple[float, float] = (4.5, 7.0)
    height_m: tuple[float, float] = (2.6, 3.4)
    boxes: tuple[int, int] = (0, 5)
    box_size_m: tuple[float, float] = (0.3, 1.0)
    box_height_m: tuple[float, float] = (0.3, 1.8)
    goal_height_m: tuple[float, float] = (1.0, 1.7)
    goal_tilt_deg: tuple[float, float] = (0.0, 18.0)
    goal_turn_deg: tuple[float, float] = (-35.0, 35.0)
    goal_roll_deg: tuple[float, float] = (-5.0, 5.0)
    #: Chance a surface is a photograph (else procedural noise), and that it is nearly plain.
    photo_share: float = 0.5
    plain_share: float = 0.1


def procedural_texture(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """An RGB texture: noise summed over three octaves from a random scale, mapped through a
    ramp of 3-5 random colours."""
    base = rng.uniform(3.0, 30.0)
    field = np.zeros((size, size), np.float32)
    for octave in range(3):
        noise = rng.normal(size=(size, size)).astype(np.float32)
        field += cv2.GaussianBlur(noise, (0, 0), base / 2**octave) * (base / 2**octave)
    field = (field - field.min()) / max(float(np.ptp(field)), 1e-6)
    colours = rng.uniform(0, 255, size=(int(rng.integers(3, 6)), 3))
    stops = np.linspace(0.0, 1.0, len(colours))
    rgb = np.stack([np.interp(field, stops, colours[:, c]) for c in range(3)], axis=-1)
    return rgb.astype(np.uint8)


def plain_texture(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A nearly uniform RGB texture (one colour with faint, fine noise)."""
    colour = rng.uniform(40, 220, size=3)
    noise = cv2.GaussianBlur(rng.normal(size=(size, size)).astype(np.float32), (0, 0), 2.0)
    return np.clip(colour + 6.0 * noise[..., None], 0, 255).astype(np.uint8)


def photo_texture(name: str, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A :data:`HELD_OUT_PHOTOS` image as RGB, its longer side at most ``size``."""
    import skimage.data

    image = np.asarray(getattr(skimage.data, HELD_OUT_PHOTOS[name])(
        **PHOTO_ARGUMENTS.get(name, {})))
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    if image.ndim == 2:
        image = np.stack([image] * 3, axis=-1)
    image = np.ascontiguousarray(image[..., :3])
    scale = size / max(image.shape[:2])
    if scale < 1:
        image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return image


def _surface_texture(rng: np.random.Generator, ranges: RoomRanges, folder: Path,
                     stem: str) -> str:
    """Writes one surface's texture into ``folder/textures`` and returns its scene path."""
    draw = rng.uniform()
    if draw < ranges.plain_share:
        image, name = plain_texture(rng), f"{stem}_plain"
    elif draw < ranges.plain_share + ranges.photo_share:
        name = str(rng.choice(sorted(HELD_OUT_PHOTOS)))
        image = None  # (loaded only when no earlier room wrote it)
    else:
        image, name = procedural_texture(rng), f"{stem}_noise"
    path = folder / "textures" / f"{name}.png"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        image = photo_texture(name) if image is None else image
        if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write texture {path}")
    return f"textures/{name}.png"


def random_room(index: int, seed: int, folder: Path, ranges: RoomRanges = RoomRanges()
                ) -> dict:
    """Room ``index`` of ``seed`` (its textures written into ``folder/textures``), as the
    scene dictionary :func:`~drake_rtvs.scenes.make_scenes.scene_yaml` writes; its initial
    pose is the goal's until :func:`write_random_rooms` draws the start."""
    from drake_rtvs.scenes.make_scenes import camera_pose, room_objects

    rng = np.random.default_rng([seed, index])
    stem = f"room_{seed}_{index:02d}"
    u = lambda pair: float(rng.uniform(*pair))  # noqa: E731
    depth, width, height = u(ranges.depth_m), u(ranges.width_m), u(ranges.height_m)
    half = width / 2
    surfaces = itertools.count()
    texture = lambda: _surface_texture(rng, ranges, folder, f"{stem}_{next(surfaces)}")  # noqa: E731
    floor, ceiling, back, left, right = (texture() for _ in range(5))
    objects = room_objects(back, left, right, floor, depth, width, height, ceiling)
    goal_xyz = np.array([u((0.3, min(2.0, depth - 3.5))), u((-(half - 1.5), half - 1.5)),
                         u(ranges.goal_height_m)])
    goal = camera_pose(goal_xyz, u(ranges.goal_tilt_deg), u(ranges.goal_turn_deg),
                       u(ranges.goal_roll_deg))
    for _ in range(int(rng.integers(ranges.boxes[0], ranges.boxes[1] + 1))):
        size = [u(ranges.box_size_m), u(ranges.box_size_m), u(ranges.box_height_m)]
        for _try in range(50):  # in front of the goal camera, clear of it and of the walls
            xy = np.array([u((goal_xyz[0] + 1.2, depth - 0.6)), u((-(half - 0.6), half - 0.6))])
            if np.linalg.norm(xy - goal_xyz[:2]) > 1.2 + 0.5 * np.hypot(*size[:2]):
                objects.append({"box": size, "xyz": [*xy, size[2] / 2],
                                "rpy_deg": [0, 0, u((-45.0, 45.0))], "texture": texture()})
                break
    description = (f"A random room ({depth:.1f} x {width:.1f} x {height:.1f} m, "
                   f"{len(objects) - 5} boxes), seed {seed}, room {index}.")
    return {"description": description, "objects": objects, "initial": goal, "goal": goal}


def write_random_rooms(count: int, seed: int, folder: Path, ranges: RoomRanges = RoomRanges()
                       ) -> list[Path]:
    """Writes ``count`` rooms of ``seed`` into ``folder`` (``room_<seed>_<index>.yaml``), each
    with a start of the protocol's default ranges drawn with ``seed``."""
    from drake_rtvs.reports.protocol import sample_starts
    from drake_rtvs.scenes.make_scenes import scene_yaml
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.se3 import xyz_rpy_from_pose

    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    folder = Path(folder)
    text = lambda room: scene_yaml(room, "drake-rtvs make-rooms",  # noqa: E731
                                   "scikit-image's sample data and procedural noise")
    paths = []
    for index in range(count):
        room = random_room(index, seed, folder, ranges)
        path = folder / f"room_{seed}_{index:02d}.yaml"
        # (the start needs the room as a scene: loaded from a draft beside it, under the room's
        # own name, which seeds the protocol's starts; the room file is written once, whole)
        draft = folder / f".{path.stem}.draft.yaml"
        try:
            save_text(draft, text(room))
            scene = dataclasses.replace(load_scene(str(draft)), name=path.stem)
            xyz, rpy = xyz_rpy_from_pose(sample_starts(scene, 1, seed)[0].X_WC)
        finally:
            draft.unlink(missing_ok=True)
        room["initial"] = {"xyz": list(xyz), "rpy_deg": list(rpy)}
        save_text(path, text(room))
        paths.append(path)
    return paths


def write_view_sheet(paths, out: Path, columns: int = 2, scale: float = 0.5) -> Path:
    """A PNG of every scene's goal view beside its start view (``columns`` pairs a row, each
    view at ``scale``): what the rooms look like."""
    from drake_base.atomic_io import atomic_path
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.scenes.scene_builder import SceneRenderer

    if not paths:
        raise ValueError("write_view_sheet needs at least one scene")
    pairs = []
    for path in paths:
        scene = load_scene(str(path))
        renderer = SceneRenderer(scene)
        views = [renderer.render(X)[0][..., :3] for X in (scene.X_WC_goal, scene.X_WC_initial)]
        pair = cv2.resize(np.hstack(views), None, fx=scale, fy=scale,
                          interpolation=cv2.INTER_AREA)
        cv2.putText(pair, scene.name, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255),
                    1, cv2.LINE_AA)
        pairs.append(pair)
    blank = np.zeros_like(pairs[0])
    pairs += [blank] * (-len(pairs) % columns)
    sheet = np.vstack([np.hstack(pairs[k:k + columns]) for k in range(0, len(pairs), columns)])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out, ".png") as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {out}")
    return out
