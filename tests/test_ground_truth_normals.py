"""The ground truth's shading normals: with a tangent-space normal map it decodes the map at each
micro-mesh hit in the low mesh's MikkTSpace frame at that hit's base point (as the `normal` mode
does); without one it keeps the micro-mesh's own interpolated normals.

Truths: the analytic normal of a displaced sinusoid; the low mesh's interpolated smooth normal
under a flat map; a NumPy float64 MikkTSpace decode (CONVENTIONS.md, "tangent basis") of a tilted
constant map on a sphere with a mirrored UV chart, where the bitangent's sign must flip; and the
base points of a tessellation, which is affine in each base face.
"""

from __future__ import annotations

import numpy as np
import pytest
from subjects import mirrored_sphere

from warpbump.config import Camera, Light, ShadeConfig
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh
from warpbump.geometry.tangents import compute_tangents
from warpbump.geometry.tessellate import tessellate
from warpbump.shading import ground_truth
from warpbump.shading.ground_truth import base_barycentrics
from warpbump.shading.renderer import Renderer, SurfaceMaps

LIGHTS = [Light(direction=(0.5, -0.6, 0.7))]
GROUND_TRUTH = ShadeConfig(mode="ground_truth")


def angle_deg(a, b) -> np.ndarray:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...i,...i", a, b)))


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ------------------------------------------------------------ a displaced sinusoid on a plane
RES, SCALE, MID = 64, 0.2, 0.5  # one wave across the 2 × 2 plane: slopes up to 17°


def sinusoid_normals(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The analytic unit normal of z = SCALE·(h(u, v) − MID) on procedural.plane(2.0), x = 2u − 1,
    y = 2v − 1, for h = 0.5 + 0.5·sin(2π·su)·cos(2π·sv), su = u − 0.5/RES, sv = 1 − v − 0.5/RES:
    the height field whose texel (col, row) centre holds 0.5 + 0.5·sin(2π·col/RES)·cos(2π·row/RES)
    (CONVENTIONS.md, "image rows")."""
    a = 2 * np.pi
    su, sv = u - 0.5 / RES, 1.0 - v - 0.5 / RES
    hu = 0.5 * a * np.cos(a * su) * np.cos(a * sv)
    hv = 0.5 * a * np.sin(a * su) * np.sin(a * sv)  # ∂/∂v of cos(a·sv) = a·sin(a·sv)
    return unit(np.stack([-SCALE * hu / 2, -SCALE * hv / 2, np.ones_like(u)], axis=-1))


def sinusoid_maps(normal_map: str) -> SurfaceMaps:
    """The sinusoid's maps: its central-difference normal map (`SurfaceMaps.from_height`), the
    exact normals at texel centres (a perfect bake), or none."""
    rows, cols = np.mgrid[:RES, :RES] / RES
    h = (0.5 + 0.5 * np.sin(2 * np.pi * cols) * np.cos(2 * np.pi * rows)).astype(np.float32)
    maps = SurfaceMaps.from_height(h, SCALE, 2.0 / RES, mid_level=MID, horizon_directions=1, device="cpu")
    if normal_map == "exact":  # the plane's frame is the identity: tangent space = world space
        cu, cv = np.meshgrid((np.arange(RES) + 0.5) / RES, 1.0 - (np.arange(RES) + 0.5) / RES)
        maps.normal_tangent = sinusoid_normals(cu, cv).astype(np.float32)
    elif normal_map == "none":
        maps.normal_tangent = None
    return maps


PLANE_VIEW = Camera(position=(0.3, -1.5, 2.6), target=(0.0, 0.0, 0.0), fov=30, width=64, height=48)


def sinusoid_errors(device: str, normal_map: str):
    """(image, angles in degrees between its normal AOV and the analytic normal at each hit pixel's
    uv) of the ground truth at the renderer's default micro-mesh subdivision (2)."""
    r = Renderer(procedural.plane(2.0, 1), sinusoid_maps(normal_map), device=device)
    img = r.render(PLANE_VIEW, LIGHTS, GROUND_TRUTH)
    assert img.hit.mean() > 0.8
    uv = img.uv[img.hit].astype(np.float64)
    return img, angle_deg(img.normal[img.hit], sinusoid_normals(uv[:, 0], uv[:, 1]))


@pytest.mark.parametrize(("normal_map", "p95", "worst"), [("from_height", 0.08, 0.1), ("exact", 0.05, 0.06)])
def test_ground_truth_normals_follow_the_normal_map(device, normal_map, p95, worst):
    """Against the analytic normal the micro-mesh's own vertex normals were off by 0.26° (p95) and
    0.55° (max) here — the bilinear micro-facets' slopes — while the normal map, central
    differences or exact at texel centres, is within 0.06° / 0.04° once interpolated."""
    img, err = sinusoid_errors(device, normal_map)
    assert img.info["ground_truth_normals"] == "normal_map"
    assert np.percentile(err, 95) < p95 and err.max() < worst, (np.percentile(err, 95), err.max())


def test_without_a_normal_map_the_micro_mesh_normals_stay(device):
    """No normal map: the micro-mesh's own normals (and their error), the same geometry, uv and
    shadows as with one, bit for bit (only the shading normal changed)."""
    bare, err = sinusoid_errors(device, "none")
    mapped, _ = sinusoid_errors(device, "from_height")
    assert bare.info["ground_truth_normals"] == "micro_mesh"
    assert np.percentile(err, 95) > 0.15  # the error the normal map removes
    for aov in ("depth", "uv", "shadow"):
        np.testing.assert_array_equal(getattr(bare, aov), getattr(mapped, aov), err_msg=aov)
    assert angle_deg(bare.normal[bare.hit], mapped.normal[mapped.hit]).mean() > 0.02


# ------------------------------------------------------------ spheres: seams, mirrored charts
SPHERE_VIEW = Camera(position=(3.0, -1.2, 1.4), target=(0.0, 0.0, 0.0), fov=40, width=64, height=48)


def sphere_maps(n_ts) -> SurfaceMaps:
    """Bumps of ±0.02 mesh units (so the micro-mesh is not the base) under a constant tangent-space
    normal map `n_ts`; the atlas does not tile."""
    rows, cols = np.mgrid[:32, :64] / np.array([32, 64])[:, None, None]
    h = (0.5 + 0.5 * np.sin(2 * np.pi * 3 * cols) * np.sin(2 * np.pi * 2 * rows)).astype(np.float32)
    nt = np.broadcast_to(np.asarray(n_ts, np.float32), (32, 64, 3)).copy()
    return SurfaceMaps(h, 0.04, 0.5, normal_tangent=nt, wrap=False)


def base_points(mesh: Mesh, camera: Camera, img) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per hit pixel (samples = 1): (low face, its barycentrics (b0, b1, b2), hit mask) of the base
    point under the pixel's hit — the low face whose UV triangle holds the pixel's uv, of those
    (charts meet along UV lines that are far apart on the mesh) the one whose point with that uv
    is nearest the hit (eye + ray·depth, within the 0.02 displacement)."""
    eye, fwd, right, up = camera.frame()
    ys, xs = np.nonzero(img.hit)
    t = np.tan(np.radians(camera.fov) / 2)
    sx = (2 * (xs + 0.5) / camera.width - 1) * t * camera.width / camera.height
    sy = (1 - 2 * (ys + 0.5) / camera.height) * t
    d = unit(fwd + sx[:, None] * right + sy[:, None] * up)
    hit = eye + d * img.depth[ys, xs, None].astype(np.float64)
    uv = img.uv[ys, xs].astype(np.float64)
    tri = mesh.corner_uvs  # (F, 3, 2)
    e0, e1 = tri[:, 0] - tri[:, 2], tri[:, 1] - tri[:, 2]
    det = e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0]
    q = uv[:, None, :] - tri[None, :, 2]  # (P, F, 2)
    b0 = (q[..., 0] * e1[:, 1] - q[..., 1] * e1[:, 0]) / det
    b1 = (e0[:, 0] * q[..., 1] - e0[:, 1] * q[..., 0]) / det
    b = np.stack([b0, b1, 1 - b0 - b1], axis=-1)  # (P, F, 3)
    point = np.einsum("pfk,fkc->pfc", b, mesh.corner_positions())
    dist = np.where(b.min(axis=-1) > -1e-6, np.linalg.norm(point - hit[:, None], axis=-1), np.inf)
    face = dist.argmin(axis=1)
    assert dist[np.arange(len(face)), face].max() < 0.03, "a hit without its base point"
    return face, b[np.arange(len(face)), face], img.hit


def mikktspace_decode(mesh: Mesh, face: np.ndarray, b: np.ndarray, n_ts: np.ndarray) -> np.ndarray:
    """CONVENTIONS.md's shader, float64: N, T the barycentric sums of the corner normals and
    MikkTSpace tangents (unnormalised), B = w·(N × T) with w the sign of the summed w,
    n = normalize(x·T + y·B + z·N)."""
    normals = mesh.shading_normals()[face].astype(np.float64)
    tangents = compute_tangents(mesh)[face].astype(np.float64)
    n = np.einsum("pk,pkc->pc", b, normals)
    t4 = np.einsum("pk,pkc->pc", b, tangents)
    t = t4[:, :3]
    w = np.where(t4[:, 3] < 0, -1.0, 1.0)
    bt = w[:, None] * np.cross(n, t)
    return unit(n_ts[0] * t + n_ts[1] * bt + n_ts[2] * n)


def render_sphere(mesh: Mesh, n_ts, device: str):
    r = Renderer(mesh, sphere_maps(n_ts), device=device, micro_subdivision=1)
    img = r.render(SPHERE_VIEW, LIGHTS, GROUND_TRUTH)
    assert img.info["ground_truth_normals"] == "normal_map"
    return img


def test_flat_map_gives_the_low_meshs_smooth_normal_at_the_base_point(device):
    """A flat (0, 0, 1) map decodes to normalize(N) whatever T and its sign: the ground truth's
    normal is the low sphere's interpolated corner normal under each hit, across its UV seam and at
    its poles — not the bumpy micro-mesh's."""
    low = procedural.uv_sphere(1.0, 8, 16)
    img = render_sphere(low, (0.0, 0.0, 1.0), device)
    face, b, hit = base_points(low, SPHERE_VIEW, img)
    want = unit(np.einsum("pk,pkc->pc", b, low.shading_normals()[face]))
    err = angle_deg(img.normal[hit], want)
    assert err.max() < 0.01, err.max()
    u = img.uv[hit][:, 0]
    assert (u < 0.05).any() and (u > 0.95).any()  # the view spans the seam


def test_tilted_map_decodes_with_the_bitangent_sign_of_each_chart(device):
    """A constant normal tilted towards +u and +v on a sphere whose u > 0.5 half is a mirrored chart
    (tangent sign w = −1): the ground truth equals the float64 MikkTSpace decode at each base point,
    and on both charts the normal leans towards the surface's +v direction (B = w·N × T; without
    the sign it would lean towards −v on the mirrored half)."""
    n_ts = unit(np.array([0.35, 0.25, 0.9]))
    low = mirrored_sphere(8, 16)
    img = render_sphere(low, n_ts, device)
    face, b, hit = base_points(low, SPHERE_VIEW, img)
    got = img.normal[hit].astype(np.float64)
    err = angle_deg(got, mikktspace_decode(low, face, b, n_ts))
    assert err.max() < 0.01, err.max()
    mirrored = low.uv_signed_areas()[face] < 0
    assert 0.2 < mirrored.mean() < 0.8  # both charts in view
    # +v on the surface: ∂P/∂v of the face, from its positions and UVs
    p, uv = low.corner_positions()[face], low.corner_uvs[face]
    e1, e2, d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    pv = (e2 * d1[:, :1] - e1 * d2[:, :1]) / det[:, None]
    n_smooth = unit(np.einsum("pk,pkc->pc", b, low.shading_normals()[face]))
    lean = np.einsum("pc,pc->p", got - n_smooth, unit(pv))
    assert (lean[mirrored] > 0.1).all() and (lean[~mirrored] > 0.1).all()


# ------------------------------------------------------------ base points of a tessellation
def test_base_barycentrics_give_each_corners_uv_and_position(monkeypatch):
    """A tessellation is affine in each base face: the barycentrics reproduce every corner's UV and
    (undisplaced) position from its base face — on mirrored charts, and through the position
    fallback on a face whose UV triangle has collapsed to a line; in chunks of 1000 faces."""
    monkeypatch.setattr(ground_truth, "_CHUNK_FACES", 1000)
    low = mirrored_sphere(6, 12)
    uv = low.corner_uvs.copy()
    uv[5] = [[0.2, 0.3], [0.25, 0.35], [0.3, 0.4]]  # zero UV area, but split: 0.07 > 1/32 texel
    low = low.replace(corner_uvs=uv)
    dense = tessellate(low, texel_density=(32, 32), max_levels=24)
    b = base_barycentrics(low, dense)
    b3 = np.concatenate([b, 1.0 - b.sum(axis=-1, keepdims=True)], axis=-1)
    assert b3.min() >= -1e-15 and b3.max() <= 1.0 + 1e-15
    parent = dense.face_polygons
    np.testing.assert_allclose(
        np.einsum("fkj,fjc->fkc", b3, low.corner_uvs[parent]), dense.corner_uvs, atol=1e-12
    )
    p = np.einsum("fkj,fjc->fkc", b3, low.corner_positions()[parent])
    np.testing.assert_allclose(p, dense.corner_positions(), atol=1e-12)
    assert (parent == 5).sum() > 1  # the collapsed face was split, so the fallback mattered


# ----------------------------------------------------------------- the micro-mesh's memory
def test_the_micro_mesh_build_reports_progress_and_its_memory(device):
    """The build reports progress (stage by stage, to the end), its time, its memory estimate
    (for a plane the estimated triangle count is the micro-mesh's own) and the process's peak."""
    from warpbump.geometry import procedural
    from warpbump.shading.ground_truth import MICRO_HOST_BYTES_PER_FACE
    from warpbump.shading.renderer import Renderer, SurfaceMaps

    h = np.linspace(0, 1, 64 * 64, dtype=np.float32).reshape(64, 64)
    renderer = Renderer(procedural.plane(1.0, 1), SurfaceMaps.from_height(h, 0.05, 1 / 64), device=device)
    seen = []
    renderer.progress = lambda done, total: seen.append((done, total))
    micro = renderer.micro_mesh()
    assert seen[-1] == (4, 4) and [d for d, _ in seen] == sorted(d for d, _ in seen) and len(seen) >= 3
    build = micro["build"]
    assert build["estimate"]["faces"] == micro["mesh"].n_faces
    assert build["estimate"]["host_bytes"] == micro["mesh"].n_faces * MICRO_HOST_BYTES_PER_FACE
    assert build["seconds"] > 0 and build["peak_resident_bytes"] > 2**20


def test_a_micro_mesh_past_the_machines_memory_is_refused_before_it_is_built(monkeypatch, capsys, tmp_path):
    """With 1 GiB available a 2 M-triangle micro-mesh (about 1.4 GiB) is refused, before it is
    built, and `shade` says so in one line and leaves no image; with the memory there, `shade`
    reports the build's triangles, time, estimate and peak."""
    import warpbump.runtime.device as device_module
    from warpbump.baking.baker import bake
    from warpbump.cli.main import main
    from warpbump.config import BakeConfig
    from warpbump.geometry import procedural
    from warpbump.io.maps import save_maps
    from warpbump.io.meshes import save_mesh
    from warpbump.shading import ground_truth
    from warpbump.types import InputError

    monkeypatch.setattr(device_module, "available_host_memory", lambda: 2**30)
    with pytest.raises(InputError, match=r"needs about 1\.4 GiB .* 1\.0 GiB available"):
        ground_truth.check_micro_memory(2_000_000, __import__("warp").get_device("cpu"))
    low = procedural.plane(1.0, 1)
    high = procedural.plane(1.0, 8)
    high = high.replace(positions=high.positions + [0, 0, 0.01])
    maps = bake(high, low, BakeConfig(size=512, front=0.05, rear=0.05, device="cpu"))
    save_maps(maps, tmp_path / "m")
    mesh = save_mesh(low, tmp_path / "low.obj")
    argv = ["shade", mesh, "--maps", tmp_path / "m", "--mode", "ground_truth", "--size", "16x12"]
    assert main([str(a) for a in [*argv, "--out", tmp_path / "gt.png"]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "needs about" in err[-1] and "GiB available" in err[-1] and "Traceback" not in "".join(err)
    assert not (tmp_path / "gt.png").exists()
    monkeypatch.undo()
    small = bake(high, low, BakeConfig(size=32, front=0.05, rear=0.05, device="cpu"))
    save_maps(small, tmp_path / "s")
    argv[3] = tmp_path / "s"
    assert main([str(a) for a in [*argv, "--out", tmp_path / "gt.png"]]) == 0
    out = capsys.readouterr().out
    from warpbump.io.maps import load_maps
    from warpbump.shading.renderer import Renderer

    faces = Renderer(low, load_maps(tmp_path / "s"), device="cpu").micro_mesh()["mesh"].n_faces
    assert f"a {faces / 1e6:.2f} M-triangle micro-mesh built in" in out and "peak resident memory" in out
    assert f"estimated {faces * ground_truth.MICRO_HOST_BYTES_PER_FACE / 2**30:.2f} GiB" in out
