"""The mesh frame and the normalised frame, checked against the definition
(thesis Algorithm 1, lines 1–5: centre the bounding box, scale so that
``(1 + α)·half-diagonal = 1``) computed here from the OBJ file itself, and
against a ray–triangle test of our own in mesh coordinates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import BUNNY, CUBE, SCENES

import rayvis

BUNNY_OBJ = SCENES / "bunny.obj"
# sampling.alpha of scenes/bunny.toml (and the default for a bare OBJ file).
ALPHA = 0.15
ROTATION_DEG = (20.0, 45.0, -30.0)


def read_obj(path: Path):
    """Vertices (float32, as the scene loader reads them) and triangles of an OBJ
    file made of `v` and triangle `f` lines."""
    vertices, faces = [], []
    for line in path.read_text().splitlines():
        fields = line.split()
        if fields and fields[0] == "v":
            vertices.append([float(c) for c in fields[1:4]])
        elif fields and fields[0] == "f":
            assert len(fields) == 4, "the fixture is triangles only"
            faces.append([int(c.split("/")[0]) - 1 for c in fields[1:]])
    return np.array(vertices, dtype=np.float32), np.array(faces, dtype=np.int64)


def rotation(degrees) -> np.ndarray:
    """About x, then y, then z (the scene format's `occluder.rotation_deg`)."""
    x, y, z = np.radians(degrees)
    rx = np.array([[1, 0, 0], [0, np.cos(x), -np.sin(x)], [0, np.sin(x), np.cos(x)]])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rz = np.array([[np.cos(z), -np.sin(z), 0], [np.sin(z), np.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


def expected_matrix(vertices: np.ndarray, rotate: np.ndarray) -> np.ndarray:
    """The mesh → normalised map by its definition, in float64."""
    rotated = vertices.astype(np.float64) @ rotate.T
    low, high = rotated.min(axis=0), rotated.max(axis=0)
    centre = 0.5 * (low + high)
    scale = 1.0 / ((1.0 + ALPHA) * 0.5 * np.linalg.norm(high - low))
    matrix = np.eye(4)
    matrix[:3, :3] = scale * rotate
    matrix[:3, 3] = -scale * centre
    return matrix


def rotated_bunny(tmp_path: Path) -> Path:
    scene = tmp_path / "rotated_bunny.toml"
    scene.write_text(
        "version = 1\n[occluder]\n"
        f"mesh = {str(BUNNY_OBJ)!r}\nrotation_deg = [{', '.join(map(str, ROTATION_DEG))}]\n"
        f"[sampling]\nalpha = {ALPHA}\n"
    )
    return scene


@pytest.fixture(params=["bunny", "rotated"])
def case(request, tmp_path):
    """A scene, its mesh-frame vertices and faces, and its expected matrix."""
    vertices, faces = read_obj(BUNNY_OBJ)
    if request.param == "bunny":
        return rayvis.load_scene(BUNNY), vertices, faces, expected_matrix(vertices, np.eye(3))
    matrix = expected_matrix(vertices, rotation(ROTATION_DEG))
    return rayvis.load_scene(rotated_bunny(tmp_path)), vertices, faces, matrix


def test_matrix_vertices_and_faces_follow_the_definition(case):
    scene, vertices, faces, matrix = case
    np.testing.assert_allclose(scene.matrix, matrix, rtol=1e-6, atol=1e-7)
    assert scene.matrix.shape == (4, 4) and scene.matrix.dtype == np.float64
    # The loader numbers vertices in their order of first use by the faces: compare
    # triangle corners, which are the same triangles in the file's order.
    assert scene.faces.dtype == np.uint32 and scene.faces.shape == faces.shape
    assert scene.vertices.dtype == np.float32 and scene.vertices.shape == vertices.shape
    corners = scene.vertices[scene.faces]
    homogeneous = np.hstack([vertices.astype(np.float64), np.ones((len(vertices), 1))])
    np.testing.assert_allclose(corners, (homogeneous @ matrix.T)[:, :3][faces], atol=2e-6)
    # The normalised occluder fits inside r_min = 1: its box half-diagonal is 1/(1 + α).
    extent = scene.vertices.max(axis=0) - scene.vertices.min(axis=0)
    assert abs(0.5 * np.linalg.norm(extent) - 1.0 / (1.0 + ALPHA)) < 1e-5
    # to_normalised rounds as the loader does: the OBJ's vertices land exactly.
    assert np.array_equal(scene.to_normalised(vertices)[faces], corners)
    back = scene.from_normalised(scene.vertices)[scene.faces]
    np.testing.assert_allclose(back, vertices[faces], atol=1e-5 * np.abs(vertices).max())
    directions = np.random.default_rng(1).normal(size=(100, 3))
    np.testing.assert_allclose(
        scene.to_normalised(directions, direction=True), directions @ matrix[:3, :3].T, rtol=1e-5, atol=1e-6
    )


def first_hit(origin: np.ndarray, direction: np.ndarray, triangles: np.ndarray) -> float:
    """Smallest t > 0 where the ray meets a triangle (Möller–Trumbore in float64)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    edge1, edge2 = b - a, c - a
    p = np.cross(direction, edge2)
    determinant = np.einsum("ij,ij->i", edge1, p)
    inverse = 1.0 / np.where(determinant == 0, np.nan, determinant)
    s = origin - a
    u = np.einsum("ij,ij->i", s, p) * inverse
    q = np.cross(s, edge1)
    v = (q @ direction) * inverse
    t = np.einsum("ij,ij->i", edge2, q) * inverse
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return float(np.min(t[hit])) if hit.any() else np.inf


def test_mesh_frame_rays_get_the_answers_of_the_same_rays_normalised(case):
    scene, vertices, faces, matrix = case
    x, y = scene.sample(20_000, seed=3)
    # The same rays in the OBJ's coordinates, by the inverse of the expected map
    # (directions of length 1/s, so that t is unchanged).
    inverse = np.linalg.inv(matrix)
    origins = x[:, :3].astype(np.float64) @ inverse[:3, :3].T + inverse[:3, 3]
    directions = x[:, 3:].astype(np.float64) @ inverse[:3, :3].T
    hit = scene.occluded(origins, directions, frame="mesh")
    # Rounding the mesh-frame rays to float32 and back moves them by an ulp or
    # two: only rays that graze a silhouette edge may change their answer.
    assert np.sum(hit != (y == 1)) <= 10, np.sum(hit != (y == 1))
    assert np.array_equal(scene.occluded(x[:, :3], x[:, 3:]), y == 1)
    # sample(frame="mesh") gives mesh-frame origins and unit directions of the same rays.
    mesh_x, mesh_y = scene.sample(20_000, seed=3, frame="mesh")
    assert np.array_equal(mesh_y, y)
    np.testing.assert_allclose(mesh_x[:, :3], origins, rtol=1e-5, atol=1e-5 * np.abs(vertices).max())
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh_x[:, 3:], unit, atol=1e-5)
    assert np.sum(scene.occluded(mesh_x[:, :3], mesh_x[:, 3:], frame="mesh") != (y == 1)) <= 10


def test_mesh_frame_t_max_is_in_mesh_units(case):
    scene, vertices, faces, matrix = case
    triangles = vertices.astype(np.float64)[faces]
    centre = vertices.astype(np.float64).mean(axis=0)
    extent = np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        # A mesh-frame ray from outside the bunny towards a point near its centre.
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        origin = np.float32(centre - 2.0 * extent * direction).astype(np.float64)
        t = first_hit(origin, direction, triangles)
        if not np.isfinite(t):
            continue
        checked += 1
        before, after = t * (1 - 1e-3), t * (1 + 1e-3)
        answers = scene.occluded([origin] * 3, [direction] * 3, t_max=[before, after, np.inf], frame="mesh")
        assert list(answers) == [False, True, True], (t, extent)
    assert checked >= 20


def test_frame_names_are_checked():
    scene = rayvis.load_scene(CUBE)
    with pytest.raises(rayvis.RayvisError, match="frame"):
        scene.occluded(np.zeros((1, 3)), np.ones((1, 3)), frame="world")
    with pytest.raises(rayvis.RayvisError, match="frame"):
        scene.sample(10, frame="object")
    with pytest.raises(rayvis.RayvisError, match=r"\(n, 3\)"):
        scene.to_normalised(np.zeros((2, 2)))
