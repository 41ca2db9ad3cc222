"""Models as Meshcat can show them offline: textured boxes as OBJ + MTL meshes, and robot glTF
files on their PNG textures.

Meshcat draws a ``Box`` in its plain colour (a perception texture is for the renderer only), and
its glTF loader decodes KTX2 (``KHR_texture_basisu``) textures with a transcoder it fetches from
the network. A replay written with :func:`viewer_models` is self-contained: boxes that carry a
texture become meshes with the same image on each face (as Drake's VTK renderer stretches it),
and every glTF file of ``drake_models`` is read from a temporary mirror whose textures name the
PNG images the same files already list.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

#: The glTF extension whose textures need a transcoder from the network.
BASISU = "KHR_texture_basisu"


def offline_gltf(document: dict) -> dict:
    """A copy of the glTF ``document`` (parsed JSON) without :data:`BASISU`: each texture keeps
    its standard ``source`` (a PNG or JPEG image). The images list is kept as it is (three.js
    loads a model only with its images in their order)."""
    doc = copy.deepcopy(document)
    textures = doc.get("textures", [])
    for texture in textures:
        extensions = texture.get("extensions", {})
        fallback = extensions.pop(BASISU, None)
        if not extensions:
            texture.pop("extensions", None)
        if "source" not in texture and fallback is not None:
            raise ValueError(f"a texture has only a {BASISU} image and no PNG/JPEG source")
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in doc:
            doc[key] = [name for name in doc[key] if name != BASISU]
            if not doc[key]:
                del doc[key]
    return doc


def mirror_with_offline_gltf(source: Path, target: Path) -> Path:
    """Mirrors the folder ``source`` at ``target``: every ``.gltf`` file rewritten by
    :func:`offline_gltf`, every other file (and every folder without a glTF file below it)
    linked, not copied. Returns ``target``."""
    source, target = Path(source), Path(target)
    target.mkdir(parents=True, exist_ok=True)
    for entry in sorted(source.iterdir()):
        out = target / entry.name
        if entry.is_dir() and any(entry.rglob("*.gltf")):
            mirror_with_offline_gltf(entry, out)
        elif entry.suffix == ".gltf":
            out.write_text(json.dumps(offline_gltf(json.loads(entry.read_text()))))
        else:
            os.symlink(entry.resolve(), out)
    return target


#: A box's faces: (outward axis, sign, the face's right axis, its up axis), in the box frame.
_FACES = ((0, 1, 1, 2), (0, -1, 1, 2), (1, 1, 0, 2), (1, -1, 0, 2), (2, 1, 0, 1), (2, -1, 0, 1))


def box_mesh(size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (24, 3), texture coordinates (24, 2) and quads (6, 4) (counter-clockwise seen
    from outside) of a box of ``size`` centred at the origin, the whole image on each face."""
    half = np.asarray(size, float) / 2
    vertices, uvs, quads = [], [], []
    for axis, sign, right, up in _FACES:
        centre, u, v = np.zeros(3), np.zeros(3), np.zeros(3)
        centre[axis], u[right], v[up] = sign * half[axis], half[right], half[up]
        if np.dot(np.cross(u, v), centre) < 0:  # keep the quad counter-clockwise from outside
            u = -u
        base = len(vertices)
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            vertices.append(centre + du * u + dv * v)
            uvs.append(((du + 1) / 2, (dv + 1) / 2))
        quads.append(range(base, base + 4))
    return np.array(vertices), np.array(uvs), np.array(quads, int)


def write_textured_box(folder: Path, name: str, size, texture: Path,
                       rgba=(1.0, 1.0, 1.0, 1.0)) -> Path:
    """Writes ``name.obj`` + ``name.mtl`` (and a copy of ``texture``) into ``folder``: a box of
    ``size`` (m) with the image on each face, tinted by ``rgba``. Returns the OBJ's path."""
    folder, texture = Path(folder), Path(texture)
    if not texture.is_file():
        raise FileNotFoundError(f"texture {str(texture)!r} not found")
    vertices, uvs, quads = box_mesh(size)
    image = f"{name}{texture.suffix}"
    shutil.copyfile(texture, folder / image)
    lines = [f"mtllib {name}.mtl", "usemtl surface"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.3f} {v:.3f}" for u, v in uvs]
    lines += ["f " + " ".join(f"{k + 1}/{k + 1}" for k in quad) for quad in quads]
    (folder / f"{name}.obj").write_text("\n".join(lines) + "\n")
    r, g, b = rgba[:3]
    (folder / f"{name}.mtl").write_text(
        f"newmtl surface\nKa {r} {g} {b}\nKd {r} {g} {b}\nd {rgba[3]}\nmap_Kd {image}\n")
    return folder / f"{name}.obj"


@contextmanager
def viewer_models(packages=()) -> Iterator[tuple[Path, dict[str, str]]]:
    """Yields a temporary folder for viewer meshes and the package paths that read each of
    ``packages`` (names, e.g. ``("drake_models",)``) from a mirror with offline glTF textures.
    Both vanish on exit, so write the replay (``StaticHtml``, which embeds every file) inside."""
    from pydrake.multibody.parsing import PackageMap

    from drake_base.packages import configure_package_map

    with tempfile.TemporaryDirectory(prefix="viewer_models_") as folder:
        folder = Path(folder)
        paths: dict[str, str] = {}
        package_map = configure_package_map(PackageMap())
        for name in dict.fromkeys(packages):
            root = Path(package_map.GetPath(name))
            paths[name] = str(mirror_with_offline_gltf(root, folder / "packages" / name))
        yield folder, paths
