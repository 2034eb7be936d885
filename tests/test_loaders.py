import numpy as np
import pytest
import trimesh

from artuv_bench.io.loaders import format_of, load_object
from artuv_bench.geometry.mesh import MeshError
from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
from artuv_bench.io.writers import save, to_trimesh


def test_scene_nodes_are_flattened_with_their_transforms(tmp_path):
    scene = trimesh.Scene()
    tm = to_trimesh(bent_strip())
    T = trimesh.transformations.translation_matrix([10, 0, 0]) @ trimesh.transformations.rotation_matrix(
        np.pi / 2, [0, 0, 1])
    scene.add_geometry(tm, geom_name="strip", node_name="a")
    scene.add_geometry(tm, geom_name="strip", node_name="b", transform=T)
    scene.add_geometry(to_trimesh(cylinder_three_islands()), geom_name="cyl", node_name="c")
    path = tmp_path / "scene.glb"
    scene.export(path)
    prims = load_object(path)
    assert [p.name for p in prims] == ["cyl", "strip", "strip_1"]
    a, b = prims[1], prims[2]
    assert np.allclose(b.V, trimesh.transform_points(a.V, T), atol=1e-5)
    assert np.array_equal(a.UV, b.UV)  # each primitive keeps its own UVs


def test_mirroring_transform_keeps_faces_front_facing(tmp_path):
    scene = trimesh.Scene()
    tm = to_trimesh(bent_strip())
    scene.add_geometry(tm, geom_name="s", node_name="s", transform=np.diag([-1.0, 1, 1, 1]))
    path = tmp_path / "mirror.glb"
    scene.export(path)
    (p,) = load_object(path)
    ref = bent_strip()
    n_ref = np.cross(*(ref.V[ref.F[:, 1:]] - ref.V[ref.F[:, :1]]).transpose(1, 0, 2)).sum(0)
    n = np.cross(*(p.V[p.F[:, 1:]] - p.V[p.F[:, :1]]).transpose(1, 0, 2)).sum(0)
    assert np.allclose(n * [-1, 1, 1], n_ref, rtol=1e-4)  # mirrored normal, same orientation


def test_duplicate_and_degenerate_faces_are_removed_and_counted(tmp_path):
    m = bent_strip()
    F = np.concatenate([m.F, m.F[:3], [[0, 0, 1]]])
    V = m.V
    from artuv_bench.geometry.mesh import Mesh
    path = save(Mesh(V, F, m.UV), tmp_path / "dup.ply")
    (p,) = load_object(path)
    assert len(p.F) == len(m.F)
    assert p.info == {"removed_degenerate_faces": 1, "removed_duplicate_faces": 3}
    (raw,) = load_object(path, clean=False)
    assert len(raw.F) == len(F)


def test_limits_are_enforced_before_parsing(tmp_path):
    path = save(bent_strip(), tmp_path / "s.glb")
    with pytest.raises(MeshError, match="file_too_large"):
        load_object(path, max_file_bytes=100)
    with pytest.raises(MeshError, match="too_many_faces"):
        load_object(path, max_faces=10)
    with pytest.raises(MeshError, match="unsupported_format"):
        load_object(tmp_path / "x.xyz")  # no loader reads the suffix: refused before the file is looked for
    # FBX is a known format now (read through Blender): a missing one is a missing file, not unsupported
    assert format_of("x.fbx") == "fbx"
    with pytest.raises(MeshError, match="missing_file"):
        load_object(tmp_path / "x.fbx")
    with pytest.raises(MeshError, match="missing_file"):
        load_object(tmp_path / "nope.glb")


def test_collada_images_that_are_not_read_log_nothing(data, caplog):
    """A COLLADA file naming textures (the PR2 arm names a base texture and a bumpmap): the images are
    not read, and trimesh's "unable to load" tracebacks (logged through ``trimesh.util``'s logger, a
    child of ``trimesh``) are filtered; other records still pass."""
    import logging

    path = data / "artist" / "realistic" / "osrf+gazebo_models" / "pr2" / "meshes" / "shoulder_v0" / "shoulder_pan.dae"
    if not path.is_file():
        pytest.skip(f"{path} is not in this data root")
    assert b"<bump" in path.read_bytes()
    with caplog.at_level(logging.DEBUG):
        prims = load_object(path, "dae")
    assert prims and all(p.has_uv for p in prims)
    messages = [r.getMessage() for r in caplog.records]
    assert not [m for m in messages if m.startswith(("unable to load", "failed to load"))], messages
