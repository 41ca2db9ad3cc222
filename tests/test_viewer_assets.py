"""Viewer models: textured boxes as OBJ meshes, glTF files on their PNG textures."""

import json

import numpy as np
import pytest

from drake_base.viewer_assets import (
    BASISU,
    box_mesh,
    mirror_with_offline_gltf,
    offline_gltf,
    viewer_models,
    write_textured_box,
)


def test_box_mesh_faces_point_outward_and_span_the_box():
    size = np.array([0.4, 1.0, 2.0])
    vertices, uvs, quads = box_mesh(size)
    assert vertices.shape == (24, 3) and uvs.shape == (24, 2) and quads.shape == (6, 4)
    np.testing.assert_allclose(vertices.min(axis=0), -size / 2)
    np.testing.assert_allclose(vertices.max(axis=0), size / 2)
    for quad in quads:
        a, b, c = vertices[quad[:3]]
        normal = np.cross(b - a, c - b)  # counter-clockwise from outside: along the outward axis
        assert np.dot(normal, vertices[quad].mean(axis=0)) > 0
        assert {tuple(uv) for uv in uvs[quad]} == {(0, 0), (1, 0), (1, 1), (0, 1)}


def test_write_textured_box_names_its_material_and_image(tmp_path):
    from drake_base.packages import MODELS_DIR

    texture = MODELS_DIR / "scenes" / "textures" / "brick.png"
    obj = write_textured_box(tmp_path, "wall", [1, 2, 3], texture, rgba=(1, 0.5, 0.5, 1))
    text = obj.read_text()
    assert text.startswith("mtllib wall.mtl") and text.count("\nf ") == 6
    mtl = (tmp_path / "wall.mtl").read_text()
    assert "map_Kd wall.png" in mtl and "Kd 1 0.5 0.5" in mtl
    assert (tmp_path / "wall.png").read_bytes() == texture.read_bytes()
    with pytest.raises(FileNotFoundError, match="texture"):
        write_textured_box(tmp_path, "x", [1, 1, 1], tmp_path / "missing.png")


def test_offline_gltf_keeps_the_standard_sources():
    document = {"extensionsUsed": [BASISU, "KHR_materials_x"],
                "textures": [{"source": 0, "extensions": {BASISU: {"source": 2}}},
                             {"source": 1}],
                "images": [{"uri": "a.png"}, {"uri": "b.png"}, {"uri": "a.ktx2"}]}
    doc = offline_gltf(document)
    assert doc["extensionsUsed"] == ["KHR_materials_x"]
    assert doc["textures"] == [{"source": 0}, {"source": 1}]
    assert doc["images"] == document["images"]
    assert document["textures"][0]["extensions"]  # the input is left alone
    with pytest.raises(ValueError, match="no PNG"):
        offline_gltf({"textures": [{"extensions": {BASISU: {"source": 0}}}]})


def test_the_panda_mirror_reads_png_textures_only(tmp_path):
    from drake_base.packages import drake_models_dir

    root = drake_models_dir()
    if root is None:
        pytest.skip("needs a local drake_models (DRAKE_MODELS_DIR)")
    mirror = mirror_with_offline_gltf(root, tmp_path / "drake_models")
    files = sorted(mirror.rglob("*.gltf"))
    assert files and len(files) == len(list(root.rglob("*.gltf")))
    for path in files:
        doc = json.loads(path.read_text())
        assert BASISU not in json.dumps(doc)
        for texture in doc.get("textures", []):
            image = doc["images"][texture["source"]]
            assert image["uri"].endswith(".png")
            assert (path.parent / image["uri"]).is_file()  # a link to the original
    assert (mirror / "franka_description" / "urdf" / "panda_arm.urdf").is_file()
    with viewer_models(["drake_models"]) as (folder, packages):
        assert folder.is_dir() and packages["drake_models"].startswith(str(folder))
    assert not folder.exists()
