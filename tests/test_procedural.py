"""Procedural meshes: orientation, unit normals, UV range, watertightness, analytic shape checks,
parameter validation, and agreement with the scene format's generator table."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, weld_positions
from warpbump.scene import format as sc
from warpbump.scene import load as scene_load
from warpbump.types import InputError

# (name, mesh, closed) for every generator, at sizes that keep the suite fast
CASES = [
    ("plane", lambda: procedural.plane(2.0, 4), False),
    ("mirrored_plane", lambda: procedural.plane(1.0, 4, mirrored_u=True), False),
    ("uv_sphere", lambda: procedural.uv_sphere(1.5, 8, 12), True),
    ("box", lambda: procedural.box(2.0), True),
    ("bumpy_sphere", lambda: procedural.bumpy_sphere(24, 48), True),
    ("rounded_box", lambda: procedural.rounded_box(), True),
    ("rounded_box_sphere", lambda: procedural.rounded_box(2.0, 1.0, 6), True),
    ("rounded_box_odd", lambda: procedural.rounded_box(1.0, 0.3, 3), True),
    ("torus", lambda: procedural.torus(), True),
    ("torus_coarse", lambda: procedural.torus(2.0, 0.5, 3, 3), True),
    *(
        (f"engraved_box_{p}", (lambda p=p: procedural.engraved_box(1.0, p, 0.03, 0.05, 0.2, 64)), True)
        for p in ("grid", "stripes", "diamonds", "rings")
    ),
]
NEW = ("rounded_box", "torus", "engraved_box")


def welded_faces(mesh: Mesh) -> np.ndarray:
    _, inverse = weld_positions(mesh.positions)
    return inverse[mesh.faces]


def directed_edges(faces: np.ndarray) -> np.ndarray:
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def signed_volume(mesh: Mesh) -> float:
    p = mesh.corner_positions()
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def euler_characteristic(mesh: Mesh) -> int:
    f = welded_faces(mesh)
    edges = np.unique(np.sort(directed_edges(f), axis=1), axis=0)
    return len(np.unique(f)) - len(edges) + len(f)


# ------------------------------------------------------------------ every generator


@pytest.mark.parametrize(("name", "build", "closed"), CASES, ids=[c[0] for c in CASES])
def test_generator_invariants(name, build, closed):
    mesh = build()
    assert mesh.has_uvs and mesh.has_normals
    # unit corner normals, and faces wound counter-clockwise seen from where the normals point
    np.testing.assert_allclose(np.linalg.norm(mesh.corner_normals, axis=-1), 1.0, atol=1e-12)
    agree = np.einsum("fj,fkj->fk", mesh.face_normals(), mesh.corner_normals)
    assert agree.min() > 0.2, name
    # UVs in [0, 1]²
    assert mesh.corner_uvs.min() >= 0.0 and mesh.corner_uvs.max() <= 1.0
    # no degenerate faces, no zero-area UV triangles
    diagnostics = mesh.diagnose()
    assert len(diagnostics.degenerate_faces) == 0 and len(diagnostics.zero_uv_area_faces) == 0
    assert diagnostics.unused_vertices == 0
    # positions are welded: no two vertices share a position
    welded, _ = weld_positions(mesh.positions)
    assert len(welded) == mesh.n_vertices
    edges = directed_edges(mesh.faces)
    _, counts = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    # no directed edge twice: consistently oriented
    assert len(np.unique(edges, axis=0)) == len(edges)
    if closed:
        assert (counts == 2).all(), name  # watertight: every edge in exactly two faces
        assert signed_volume(mesh) > 0  # the normals point outward
    else:
        assert counts.max() <= 2 and (counts == 1).any()


def test_closed_surfaces_topology():
    assert euler_characteristic(procedural.box()) == 2
    assert euler_characteristic(procedural.uv_sphere(1.0, 6, 8)) == 2
    assert euler_characteristic(procedural.rounded_box()) == 2
    assert euler_characteristic(procedural.rounded_box(1.0, 0.5, 2)) == 2
    assert euler_characteristic(procedural.engraved_box(segments=48, spacing=0.3, width=0.05)) == 2
    assert euler_characteristic(procedural.torus(1.0, 0.3, 5, 4)) == 0


def test_plane_boundary_and_mirroring():
    mesh = procedural.plane(1.0, 3)
    edges = np.sort(directed_edges(mesh.faces), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.count_nonzero(counts == 1) == 4 * 3
    mirrored = procedural.plane(1.0, 4, mirrored_u=True)
    right = mirrored.corner_positions()[:, :, 0].mean(axis=1) > 0
    assert (mirrored.uv_signed_areas()[right] < 0).all() and (mirrored.uv_signed_areas()[~right] > 0).all()


def test_existing_generators_validate():
    for call in (
        lambda: procedural.plane(1.0, 0),
        lambda: procedural.plane(1.0, 3, mirrored_u=True),
        lambda: procedural.uv_sphere(1.0, 1, 8),
        lambda: procedural.uv_sphere(1.0, 4, 2),
        lambda: procedural.bumpy_sphere(1, 8),
    ):
        with pytest.raises(InputError):
            call()


# ------------------------------------------------------------------ rounded box


def _box_rects() -> np.ndarray:
    """(6, 4) UV rectangles (u_lo, v_lo, u_hi, v_hi) of `box`'s charts, with the chart normals."""
    box = procedural.box()
    normals = box.corner_normals[:, 0]
    rects, axes = [], []
    for k in range(0, 12, 2):
        uv = box.corner_uvs[k : k + 2].reshape(-1, 2)
        rects.append([*uv.min(axis=0), *uv.max(axis=0)])
        axes.append(normals[k])
    return np.array(rects), np.array(axes)


def _chart_of_faces(mesh: Mesh) -> np.ndarray:
    """Index of the `box` chart rectangle holding each face's UVs (−1: none)."""
    rects, _ = _box_rects()
    uv = mesh.corner_uvs
    chart = np.full(mesh.n_faces, -1)
    for k, (u0, v0, u1, v1) in enumerate(rects):
        inside = (uv[..., 0] >= u0) & (uv[..., 0] <= u1) & (uv[..., 1] >= v0) & (uv[..., 1] <= v1)
        chart[inside.all(axis=1)] = k
    return chart


def assert_box_layout(mesh: Mesh, *, exact_rect: bool = True):
    """Every face lies in the `box` chart of its cube face direction; the charts fill their rectangles."""
    rects, axes = _box_rects()
    chart = _chart_of_faces(mesh)
    assert (chart >= 0).all()
    centroid = mesh.corner_positions().mean(axis=1)
    direction = axes[chart]
    # the chart's face direction is the dominant direction of each face's centroid
    dominant = np.argmax(np.abs(centroid), axis=1)
    assert (np.abs(direction).argmax(axis=1) == dominant).all()
    assert (np.sign(centroid[np.arange(len(centroid)), dominant]) == direction.sum(axis=1)).all()
    area = mesh.uv_signed_areas()
    assert (area > 0).all()
    if exact_rect:  # the charts exactly tile their rectangles: no overlaps, no gaps
        rect_area = (rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
        np.testing.assert_allclose(np.bincount(chart, area, minlength=6), rect_area, rtol=1e-12)


@pytest.mark.parametrize(("size", "radius", "segments"), [(1.0, 0.1, 4), (2.0, 0.5, 7), (3.0, 1.5, 8)])
def test_rounded_box_shape(size, radius, segments):
    mesh = procedural.rounded_box(size, radius, segments)
    half, inner = size / 2, size / 2 - radius
    lo, hi = mesh.bounds()
    np.testing.assert_array_equal(lo, -half)
    np.testing.assert_array_equal(hi, half)
    p = mesh.positions
    nearest = np.clip(p, -inner, inner)
    # every vertex at distance radius from the inner box, its normal pointing away from it
    np.testing.assert_allclose(np.linalg.norm(p - nearest, axis=1), radius, rtol=1e-12)
    corner_dir = ((p - nearest) / radius)[mesh.faces]
    np.testing.assert_allclose(mesh.corner_normals, corner_dir, atol=1e-12)
    # smooth: one normal per position (no hard edges, no normal seams)
    n = np.zeros_like(p)
    n[mesh.faces.reshape(-1)] = mesh.corner_normals.reshape(-1, 3)
    np.testing.assert_allclose(n[mesh.faces], mesh.corner_normals, atol=1e-12)
    # the corners: along the diagonal at the rounded distance inner·√3 + radius
    diag = p @ (np.ones(3) / math.sqrt(3))
    assert diag.max() == pytest.approx(inner * math.sqrt(3) + radius, rel=1e-12)
    assert diag.min() == pytest.approx(-(inner * math.sqrt(3) + radius), rel=1e-12)
    # flat faces: the vertices with an axis normal lie on the face plane; when the face has a flat
    # part, its four flat corners (±inner, ±inner) span the face centre
    for axis in range(3):
        for sign in (1.0, -1.0):
            e = np.zeros(3)
            e[axis] = sign
            flat = np.all(n == e, axis=1)
            assert (p[flat, axis] == sign * half).all()
            others = np.delete(p[flat], axis, axis=1)
            expected = 4 if inner > 0 else 1
            assert len(np.unique(others, axis=0)) == expected
            assert np.abs(others).max() == pytest.approx(inner)
    assert_box_layout(mesh)
    # volume of the rounded cube (Steiner): s³ + 6s²r + 3πsr² + 4πr³/3, s = 2·inner, from below
    s = 2 * inner
    exact = s**3 + 6 * s * s * radius + 3 * math.pi * s * radius**2 + 4 * math.pi * radius**3 / 3
    assert 0.95 * exact < signed_volume(mesh) < exact


def test_rounded_box_segments():
    a, b = procedural.rounded_box(1.0, 0.2, 3), procedural.rounded_box(1.0, 0.2, 4)
    np.testing.assert_array_equal(a.positions, b.positions)  # odd counts round up to even
    # 4 segments per quarter circle: the edge x = y = +inner, z = 0 holds 5 normal directions
    p, inner = b.positions, 0.3
    ring = p[(p[:, 2] == inner) & (p[:, 0] >= inner) & (p[:, 1] >= inner)]  # where the flat band ends
    angles = np.sort(np.arctan2(ring[:, 1] - inner, ring[:, 0] - inner))
    np.testing.assert_allclose(angles, np.arange(5) * np.pi / 8, atol=1e-12)
    fine = procedural.rounded_box(1.0, 0.2, 16)
    assert fine.n_faces > b.n_faces


def test_rounded_box_validation():
    for kwargs in (
        {"size": 0.0},
        {"radius": 0.0},
        {"radius": -0.1},
        {"size": 1.0, "radius": 0.51},
        {"segments": 0},
        {"segments": 2.5},
        {"size": float("nan")},
    ):
        with pytest.raises(InputError):
            procedural.rounded_box(**kwargs)
    procedural.rounded_box(1.0, 0.5, 1)  # radius = size/2 is allowed: a sphere


# ------------------------------------------------------------------ torus


@pytest.mark.parametrize(("R", "r", "nu", "nv"), [(1.0, 0.25, 64, 32), (3.0, 2.0, 5, 7)])
def test_torus_shape(R, r, nu, nv):
    mesh = procedural.torus(R, r, nu, nv)
    assert mesh.n_vertices == nu * nv and mesh.n_faces == 2 * nu * nv
    p = mesh.positions
    rho = np.hypot(p[:, 0], p[:, 1])
    # every vertex at distance r from the major circle
    np.testing.assert_allclose(np.hypot(rho - R, p[:, 2]), r, rtol=1e-12)
    # analytic normals
    centre = np.stack([p[:, 0] * R / rho, p[:, 1] * R / rho, np.zeros(len(p))], axis=1)
    np.testing.assert_allclose(mesh.corner_normals, ((p - centre) / r)[mesh.faces], atol=1e-12)
    # u along the major circle, v along the minor one, seams at 0 ≡ 1
    cp = mesh.corner_positions()
    theta = np.arctan2(cp[..., 1], cp[..., 0]) / (2 * np.pi) % 1.0
    phi = np.arctan2(cp[..., 2], np.hypot(cp[..., 0], cp[..., 1]) - R) / (2 * np.pi) % 1.0
    uv = mesh.corner_uvs

    def same_on_circle(a, b):
        d = np.abs(a - b)
        return np.minimum(d, 1 - d)

    assert same_on_circle(uv[..., 0], theta).max() < 1e-9
    assert same_on_circle(uv[..., 1], phi).max() < 1e-9
    assert (uv[..., 0] == 1.0).any() and (uv[..., 1] == 1.0).any()
    # the seams split UVs, not positions: (nu + 1)(nv + 1) distinct (vertex, uv) corners
    corners = np.concatenate([mesh.faces.reshape(-1, 1), uv.reshape(-1, 2)], axis=1)
    assert len(np.unique(corners, axis=0)) == (nu + 1) * (nv + 1)
    # no face's UVs wrap across a seam
    assert (np.ptp(uv[..., 0], axis=1) < 0.5).all() and (np.ptp(uv[..., 1], axis=1) < 0.5).all()
    assert (mesh.uv_signed_areas() > 0).all()
    if nu >= 32:
        assert signed_volume(mesh) == pytest.approx(2 * math.pi**2 * R * r * r, rel=0.02)


def test_torus_validation():
    for kwargs in (
        {"major_radius": 0.0},
        {"minor_radius": 0.0},
        {"major_radius": 1.0, "minor_radius": 1.0},
        {"major_radius": 1.0, "minor_radius": 1.5},
        {"major_segments": 2},
        {"minor_segments": 2},
        {"minor_segments": 3.5},
    ):
        with pytest.raises(InputError):
            procedural.torus(**kwargs)


# ------------------------------------------------------------------ engraved box


def _engraving_layout(size, width, depth, spacing, segments):
    """The documented rim, groove count K and extent E of `engraved_box`."""
    half = size / 2
    limit = half - (max(width, depth) + 2 * size / segments)
    count = math.floor((limit - width / 2) / spacing)
    extent = count * spacing + width / 2 if count >= 1 else limit
    return half, count, extent


def _expected_fraction(pattern, size, width, spacing, count, extent):
    """The engraved area of a face over its area, from the pattern's geometry."""
    lines = 2 * count + 1
    if pattern == "grid":
        area = 2 * lines * width * 2 * extent - (lines * width) ** 2
    elif pattern == "stripes":
        area = lines * width * 2 * extent
    elif pattern == "diamonds":
        f = width / spacing
        area = (2 * extent) ** 2 * (2 * f - f * f)
    else:
        area = sum(8 * k * spacing * width for k in range(1, count + 1))
    return area / size**2


@pytest.mark.parametrize("pattern", ["grid", "stripes", "diamonds", "rings"])
def test_engraved_box_shape(pattern):
    size, depth, width, spacing, segments = 2.0, 0.04, 0.1, 0.4, 120
    mesh = procedural.engraved_box(size, pattern, depth, width, spacing, segments)
    half, count, extent = _engraving_layout(size, width, depth, spacing, segments)
    info = mesh.metadata["engraving"]
    assert info["pattern"] == pattern and info["grooves"] == count
    assert info["extent"] == pytest.approx(extent, rel=1e-12)
    assert mesh.n_faces == 6 * 2 * segments**2
    lo, hi = mesh.bounds()
    np.testing.assert_array_equal(lo, -half)
    np.testing.assert_array_equal(hi, half)
    p = mesh.positions
    a = np.abs(p)
    on_cube = a.max(axis=1) == half
    sunk = np.isclose(a, half - depth, rtol=0, atol=1e-12)
    # every vertex is on the cube or exactly depth inside along one face normal, within the extent
    assert (on_cube ^ (sunk.sum(axis=1) == 1)).all()
    assert not (on_cube & sunk.any(axis=1)).any()
    engraved = ~on_cube
    inplane = np.where(sunk[engraved], 0.0, a[engraved])
    assert inplane.max() <= extent + 1e-12
    # the engraving stays off the cube edges: cube edge vertices and the rim are flat
    rim = max(width, depth) + 2 * size / segments
    assert inplane.max() < half - rim + 1e-12
    # the same pattern on every face, covering a plausible fraction of it
    axis = np.argmax(np.where(sunk, 1, 0), axis=1)
    per_face = []
    for k in range(3):
        for sign in (1, -1):
            face = engraved & (axis == k) & (np.sign(p[:, k]) == sign)
            per_face.append(int(face.sum()))
    assert len(set(per_face)) == 1 and per_face[0] > 0
    fraction = per_face[0] / (segments + 1) ** 2
    expected = _expected_fraction(pattern, size, width, spacing, count, extent)
    assert fraction == pytest.approx(expected, rel=0.2), (fraction, expected)
    # symmetric about the face centre, on the +z face
    top = p[engraved & (axis == 2) & (p[:, 2] > 0)][:, :2]
    key = {tuple(v) for v in np.round(top, 9)}
    assert key == {tuple(v) for v in np.round(-top, 9)}
    assert key == {tuple(v) for v in np.round(top * [-1, 1], 9)}
    # the volume lost is about the engraved area times the depth
    lost = size**3 - signed_volume(mesh)
    assert lost == pytest.approx(6 * expected * size**2 * depth, rel=0.35)


def test_engraved_box_companion_of_box():
    size = 1.5
    mesh = procedural.engraved_box(size, "grid", 0.02, 0.05, 0.25, 60)
    box = procedural.box(size)
    # the UV layout is box's: same charts, and the cube corners carry box's corner UVs
    assert_box_layout(mesh)
    ours = {
        (tuple(pos), tuple(uv))
        for pos, uv in zip(
            mesh.corner_positions().reshape(-1, 3), mesh.corner_uvs.reshape(-1, 2), strict=True
        )
    }
    for pos, uv in zip(box.corner_positions().reshape(-1, 3), box.corner_uvs.reshape(-1, 2), strict=True):
        assert (tuple(pos), tuple(uv)) in ours
    # the box's eight corners are vertices, and no vertex lies outside the box
    assert {tuple(v) for v in box.positions} <= {tuple(v) for v in mesh.positions}
    # normals: smooth within a face, from the displaced geometry, hard across the cube edges; on
    # the flat parts they are the box's face normals exactly
    chart = _chart_of_faces(mesh)
    _, axes = _box_rects()
    flat_face = np.all(np.abs(mesh.corner_positions()).max(axis=2) == size / 2, axis=1)
    n_dot = np.einsum("fkj,fj->fk", mesh.corner_normals, axes[chart])
    face_dot = np.einsum("fj,fj->f", mesh.face_normals(), axes[chart])
    assert (n_dot > 0).all() and (face_dot > 0).all()
    # faces of the flat rim, two cells or more away from the outermost groove
    extent, cell = mesh.metadata["engraving"]["extent"], size / 60
    inplane = np.sort(np.abs(mesh.corner_positions()), axis=2)[..., 1]  # the larger in-plane |coordinate|
    rim = flat_face & (inplane.min(axis=1) > extent + 2 * cell)
    assert rim.sum() > 6 * 4 * 60
    np.testing.assert_array_equal(mesh.corner_normals[rim], np.repeat(axes[chart][rim, None], 3, axis=1))
    walls = face_dot < 0.99
    assert walls.any()
    assert (np.abs(n_dot[walls] - 1) > 1e-6).any()  # the walls tilt the corner normals
    # corner normals of the walls are smoothed: one normal per vertex within a chart
    for k in range(6):
        faces = mesh.faces[chart == k].reshape(-1)
        normals = mesh.corner_normals[chart == k].reshape(-1, 3)
        first = np.zeros((mesh.n_vertices, 3))
        first[faces] = normals
        np.testing.assert_allclose(first[faces], normals, atol=1e-12)


def test_engraved_box_default_build():
    mesh = procedural.engraved_box()
    assert mesh.n_faces == 6 * 2 * 256**2
    assert mesh.metadata["engraving"]["grooves"] >= 1


def test_engraved_box_validation():
    for kwargs in (
        {"size": -1.0},
        {"pattern": "checker"},
        {"depth": 0.0},
        {"depth": 0.5},
        {"width": 0.2},  # = spacing
        {"width": 0.3},
        {"spacing": 0.0},
        {"segments": 0},
        {"segments": 10.5},
        {"segments": 2},  # no room for the flat rim
        {"pattern": "rings", "spacing": 0.6, "width": 0.02},  # no ring fits
    ):
        with pytest.raises(InputError):
            procedural.engraved_box(**{"segments": 32, **kwargs})
    # the centre groove alone still fits for the other patterns
    mesh = procedural.engraved_box(1.0, "grid", 0.02, 0.02, 0.6, 32)
    assert mesh.metadata["engraving"]["grooves"] == 0


# ------------------------------------------------------------------ the scene format's table


@pytest.mark.parametrize("name", list(sc.GENERATORS))
def test_signature_matches_scene_table(name):
    function, _doc, fields, _check = sc.GENERATORS[name]
    parameters = inspect.signature(getattr(procedural, function)).parameters
    # exactly the scene's keys, with the scene's defaults
    assert list(parameters) == [f.name for f in fields]
    for field in fields:
        assert parameters[field.name].default == field.default, (name, field.name)


@pytest.mark.parametrize("name", NEW)
def test_scene_defaults_build(name, tmp_path):
    from warpbump.scene.run import build_mesh

    path = tmp_path / "scene.toml"
    extra = "segments = 64\n" if name == "engraved_box" else ""
    path.write_text(
        f'[meshes.m]\ngenerator = "{name}"\n{extra}\n[maps]\nheight = "bricks"\n', encoding="utf-8"
    )
    scene = scene_load.load_scene(path)
    mesh = build_mesh(scene.meshes["m"])
    assert mesh.name == "m" and mesh.n_faces > 0


def test_scene_bounds_agree():
    """Values the scene validator accepts at its limits build; those it rejects raise here too."""
    procedural.rounded_box(1.0, 0.5, 1)
    with pytest.raises(InputError):
        procedural.rounded_box(1.0, 0.5000001, 4)
    procedural.torus(1.0, 0.999, 3, 3)
    with pytest.raises(InputError):
        procedural.torus(1.0, 1.0)
    with pytest.raises(InputError):
        procedural.engraved_box(1.0, "grid", 0.5, segments=32)
    with pytest.raises(InputError):
        procedural.engraved_box(1.0, "grid", 0.02, 0.2, 0.2, segments=32)
    for pattern in sc.GENERATORS["engraved_box"][2][1].type.choices:
        procedural.engraved_box(pattern=pattern, segments=32)


def test_bumpy_sphere_normal_is_the_normal_of_its_surface():
    """The analytic normal against central differences of the documented surface
    r(x̂) = 1 + a·sin(f·x)·cos(f·y)·sin(f·z), written out here (not the module's gradient)."""
    a, f = 0.05, 4
    rng = np.random.default_rng(11)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)

    def surface(u):
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        r = 1 + a * np.sin(f * u[..., 0]) * np.cos(f * u[..., 1]) * np.sin(f * u[..., 2])
        return u * r[..., None]

    t1 = np.cross(d, rng.normal(size=3))
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(d, t1)
    eps = 1e-5
    du = surface(d + eps * t1) - surface(d - eps * t1)
    dv = surface(d + eps * t2) - surface(d - eps * t2)
    fd = np.cross(du, dv)
    fd /= np.linalg.norm(fd, axis=1, keepdims=True)
    fd *= np.sign(np.einsum("ij,ij->i", fd, d))[:, None]  # outward
    n = procedural.bumpy_sphere_normal(surface(d), amplitude=a, frequency=f)
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, fd), -1, 1))).max() < 1e-3
    mesh = procedural.bumpy_sphere(16, 32, amplitude=a, frequency=f)
    np.testing.assert_allclose(
        mesh.corner_normals.reshape(-1, 3),
        procedural.bumpy_sphere_normal(mesh.corner_positions().reshape(-1, 3), amplitude=a, frequency=f),
        atol=1e-12,
    )
