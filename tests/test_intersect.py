"""Self-intersection detection and fold prediction (warpbump.displacement.intersect).

Exact flagged-face sets on constructed meshes, scale independence, and agreement with an
independent brute-force oracle that evaluates the definition ("the open triangles meet") in exact
integer/rational arithmetic on every pair.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from warpbump.displacement import intersect
from warpbump.displacement.folds import face_critical_strength, predict_folds, principal_curvatures
from warpbump.displacement.intersect import BVH_CONSTRUCTORS, PAIR_SEARCHES, check_self_intersections
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, weld_positions
from warpbump.runtime.device import device_names
from warpbump.types import InputError, IntersectionFlag

INTERSECTING = int(IntersectionFlag.INTERSECTING)
FLIPPED = int(IntersectionFlag.FLIPPED)
DEGENERATE = int(IntersectionFlag.DEGENERATE)


@pytest.fixture(
    params=[(d, s) for d in device_names() for s in PAIR_SEARCHES], ids=lambda p: f"{p[0]}-{p[1]}"
)
def device(request, monkeypatch) -> str:
    """Every device, with each pair search as the default there (the fused and the split
    search must give the same reports)."""
    name, search = request.param
    monkeypatch.setitem(intersect.DEFAULT_PAIR_SEARCH, "cuda" if name.startswith("cuda") else "cpu", search)
    return name


def flagged(report, flag) -> set[int]:
    return set(np.flatnonzero(report.face_flags & flag).tolist())


def pair_set(report) -> set[tuple[int, int]]:
    return {(int(a), int(b)) for a, b in report.pairs}


def tris(*triangles) -> Mesh:
    """A triangle soup mesh (positions repeated per triangle; shared by position only)."""
    pos = np.array(triangles, dtype=np.float64).reshape(-1, 3)
    return Mesh(pos, np.arange(len(pos)).reshape(-1, 3))


# --------------------------------------------------------------------------- constructions
def extrude(polyline, n_cols: int = 3, depth: float = 1.5) -> Mesh:
    """Extrude a polyline in the (x, z) plane along y. Strip k (polyline points k → k+1) has
    faces 2·n_cols·k … 2·n_cols·(k+1) − 1; its normal is (−dz, 0, dx) (left of the direction)."""
    poly = np.asarray(polyline, dtype=np.float64)
    m = len(poly)
    ys = np.linspace(0.0, depth, n_cols + 1)
    pos = np.array([[x, y, z] for x, z in poly for y in ys])

    def vid(k, c):
        return k * (n_cols + 1) + c

    faces = []
    for k in range(m - 1):
        for c in range(n_cols):
            a, b, cc, d = vid(k, c), vid(k + 1, c), vid(k + 1, c + 1), vid(k, c + 1)
            faces += [[a, b, cc], [a, cc, d]]
    return Mesh(pos, np.array(faces))


def strip_faces(k: int, n_cols: int = 3) -> set[int]:
    return set(range(2 * n_cols * k, 2 * n_cols * (k + 1)))


# The folded spike: a tall narrow fin (0.25 wide, 3.5 tall) on a plane, extruded along y. Its tip
# A = (0.125, 3.5) is folded over to A' = (3.5, -0.5): strip 4 (P1 → A') now crosses the fin's right
# wall (strip 6, at z = 2.75) and the plane (strip 9, at x = 3.0); strip 5 (A' → P3) crosses the
# plane (strip 9, at x ≈ 3.036). Strips 4 and 5 are turned over (FLIPPED).
_PLANE_LEFT = [(-3.0, 0.0), (-2.0, 0.0), (-1.0, 0.0), (0.0, 0.0)]
_PLANE_RIGHT = [(1.25, 0.0), (2.25, 0.0), (3.25, 0.0), (4.25, 0.0), (5.25, 0.0)]
_FIN = [(0.0, 3.0), (0.125, 3.5), (0.25, 3.0), (0.25, 0.0)]
_FIN_FOLDED = [(0.0, 3.0), (3.5, -0.5), (0.25, 3.0), (0.25, 0.0)]


def spike(folded: bool) -> Mesh:
    return extrude(_PLANE_LEFT + (_FIN_FOLDED if folded else _FIN) + _PLANE_RIGHT)


# U channel: left wall x = -0.5 (strips 0-7, top to bottom), floor (strips 8-11), right wall
# x = 0.5 (strips 12-19, bottom to top); rows every 0.25 up to z = 2; normals point inside.
def channel() -> Mesh:
    zs = np.arange(8, -1, -1) * 0.25
    left = [(-0.5, z) for z in zs]
    floor = [(-0.25, 0.0), (0.0, 0.0), (0.25, 0.0), (0.5, 0.0)]
    right = [(0.5, z) for z in zs[::-1][1:]]
    return extrude(left + floor + right)


def channel_displacement(mesh: Mesh) -> np.ndarray:
    """0 up to z = 0.5, then a ramp to 0.8 at z = 2: the walls meet at z = 1.4375 (inside the
    band 1.25 … 1.5 = left strip 2 and right strip 17), where each has moved by half the gap."""
    z = mesh.positions[:, 2]
    return 0.8 * np.clip((z - 0.5) / 1.5, 0.0, 1.0)


# ------------------------------------------------------------------------------ exact oracle
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _overlap_2d(A, B) -> bool:
    """Open 2-D triangles overlap iff no edge line of either weakly separates them."""
    for X, Y in ((A, B), (B, A)):
        for k in range(3):
            a, b, c = X[k], X[(k + 1) % 3], X[(k + 2) % 3]
            e = (b[0] - a[0], b[1] - a[1])
            side = e[0] * (c[1] - a[1]) - e[1] * (c[0] - a[0])
            if all((e[0] * (y[1] - a[1]) - e[1] * (y[0] - a[0])) * side <= 0 for y in Y):
                return False
    return True


def _chord(P, d, u):
    ts = [Fraction(_dot(u, P[k])) for k in range(3) if d[k] == 0]
    for i in range(3):
        j = (i + 1) % 3
        if d[i] * d[j] < 0:
            ts.append(Fraction(_dot(u, P[i])) + Fraction(_dot(u, _sub(P[j], P[i])) * d[i], d[i] - d[j]))
    return min(ts), max(ts)


def oracle_pair(P, Q) -> bool:
    """Do the open triangles P, Q (3 integer points each) meet? Exact; no topology used."""
    n1 = _cross(_sub(P[1], P[0]), _sub(P[2], P[0]))
    n2 = _cross(_sub(Q[1], Q[0]), _sub(Q[2], Q[0]))
    dp = [_dot(n2, _sub(p, Q[0])) for p in P]
    if all(x == 0 for x in dp):
        axis = max(range(3), key=lambda k: abs(n2[k]))
        keep = [k for k in range(3) if k != axis]
        return _overlap_2d([(p[keep[0]], p[keep[1]]) for p in P], [(q[keep[0]], q[keep[1]]) for q in Q])
    dq = [_dot(n1, _sub(q, P[0])) for q in Q]
    if not (min(dp) < 0 < max(dp)) or not (min(dq) < 0 < max(dq)):
        return False
    u = _cross(n1, n2)
    lo1, hi1 = _chord(P, dp, u)
    lo2, hi2 = _chord(Q, dq, u)
    return max(lo1, lo2) < min(hi1, hi2)


def oracle(int_positions: np.ndarray, faces: np.ndarray) -> tuple[set, set]:
    """(pairs, degenerate faces) by brute force over all pairs, exact integer arithmetic."""
    pts = [tuple(int(c) for c in p) for p in int_positions]
    tri = [[pts[i] for i in f] for f in faces]
    bad = set()
    for f, t in enumerate(tri):
        if _cross(_sub(t[1], t[0]), _sub(t[2], t[0])) == (0, 0, 0):
            bad.add(f)
    lo = [tuple(min(p[k] for p in t) for k in range(3)) for t in tri]
    hi = [tuple(max(p[k] for p in t) for k in range(3)) for t in tri]
    pairs = set()
    for i in range(len(tri)):
        for j in range(i + 1, len(tri)):
            if i in bad or j in bad:
                continue
            if any(hi[i][k] < lo[j][k] or hi[j][k] < lo[i][k] for k in range(3)):
                continue  # exact: disjoint closed boxes
            if oracle_pair(tri[i], tri[j]):
                pairs.add((i, j))
    return pairs, bad


def random_case(rng, kind: str):
    """(integer positions, faces, float scale) of a small random mesh with many shared vertices."""
    if kind == "lattice":  # tiny integer lattice: lots of exact touching / coplanar contacts
        ipos = rng.integers(0, 4, size=(14, 3))
        n_faces, scale = 18, 0.5
    elif kind == "planar":  # everything in z = 0: coplanar overlaps and touches
        ipos = np.concatenate([rng.integers(0, 5, size=(12, 2)), np.zeros((12, 1), np.int64)], 1)
        n_faces, scale = 16, 0.25
    elif kind == "float":  # generic 20-bit coordinates
        ipos = rng.integers(0, 2**20, size=(12, 3))
        n_faces, scale = 24, 2.0**-20
    else:  # "seam": generic coordinates, some positions duplicated under other vertex ids
        base = rng.integers(0, 2**20, size=(9, 3))
        ipos = np.concatenate([base, base[rng.integers(0, 9, size=5)]])
        n_faces, scale = 24, 2.0**-20
    faces = np.array([rng.choice(len(ipos), 3, replace=False) for _ in range(n_faces)])
    return ipos, faces, scale


# ------------------------------------------------------------------- float64 NumPy oracle
def numpy_oracle(positions: np.ndarray, faces: np.ndarray, tol: float = 1e-10) -> tuple[set, set]:
    """(pairs, degenerate faces) by brute force over *all* pairs in vectorised float64, from the
    definition ("the open triangles meet") with no topology dispatch: a corner of one face at the
    same position (==) as a corner of the other lies exactly on its plane, every other plane
    distance, edge-line distance and chord overlap of at most `tol` · (the pair's box size) is
    zero. Coplanar pairs: separating edge lines in the projection dropping the normal's dominant
    axis; otherwise both faces must straddle the other's plane and the open chords on the
    planes' common line must overlap."""
    tri = np.asarray(positions, dtype=np.float64)[np.asarray(faces)]
    n_faces = len(tri)
    e0, e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]
    lmax = np.max([np.einsum("ij,ij->i", e, e) for e in (e0, e1, e2)], axis=0)
    cross = np.cross(e0, tri[:, 2] - tri[:, 0])
    twice_area = np.linalg.norm(cross, axis=1)
    bad = (lmax <= 0) | (twice_area <= 1e-10 * lmax)
    normal = cross / np.where(twice_area > 0, twice_area, 1.0)[:, None]
    ii, jj = np.triu_indices(n_faces, 1)
    keep = ~bad[ii] & ~bad[jj]
    ii, jj = ii[keep], jj[keep]
    P, Q = tri[ii], tri[jj]
    n1, n2 = normal[ii], normal[jj]
    both = np.concatenate([P, Q], axis=1)
    sigma = (both.max(axis=1) - both.min(axis=1)).max(axis=1)
    eps = tol * sigma
    same = (P[:, :, None, :] == Q[:, None, :, :]).all(axis=-1)  # (M, 3 of P, 3 of Q)

    def plane_distances(X, n, Y, on_plane):
        d = np.einsum("mc,mkc->mk", n, X - Y[:, :1])
        d[np.abs(d) <= eps[:, None]] = 0.0
        d[on_plane] = 0.0
        return d

    dP = plane_distances(P, n2, Q, same.any(axis=2))
    dQ = plane_distances(Q, n1, P, same.any(axis=1))
    cop_q = (dP == 0).all(axis=1)
    cop_p = ~cop_q & (dQ == 0).all(axis=1)
    coplanar = cop_q | cop_p

    # coplanar pairs: 2-D overlap of positive area (no edge line weakly separates)
    axis = np.where(cop_q, np.abs(n2).argmax(axis=1), np.abs(n1).argmax(axis=1))
    drop = np.array([[1, 2], [2, 0], [0, 1]])[axis]  # the kept coordinates, as in the kernel
    P2 = np.take_along_axis(P, drop[:, None, :], axis=2)
    Q2 = np.take_along_axis(Q, drop[:, None, :], axis=2)
    separated = np.zeros(len(ii), dtype=bool)
    for X, Y in ((P2, Q2), (Q2, P2)):
        for k in range(3):
            a, b, c = X[:, k], X[:, (k + 1) % 3], X[:, (k + 2) % 3]
            e = b - a
            length = np.maximum(np.linalg.norm(e, axis=1), 1e-300)  # 0 only off the coplanar pairs
            side = np.sign(e[:, 0] * (c[:, 1] - a[:, 1]) - e[:, 1] * (c[:, 0] - a[:, 0]))
            s = e[:, None, 0] * (Y[..., 1] - a[:, None, 1]) - e[:, None, 1] * (Y[..., 0] - a[:, None, 0])
            s = s * side[:, None] / length[:, None]
            separated |= (s <= eps[:, None]).all(axis=1)
    hit_coplanar = coplanar & ~separated

    # crossing pairs: both straddle, then the open chords overlap
    straddle = (dP.min(1) < 0) & (dP.max(1) > 0) & (dQ.min(1) < 0) & (dQ.max(1) > 0) & ~coplanar
    u = np.cross(n1, n2)
    u /= np.maximum(np.linalg.norm(u, axis=1), 1e-300)[:, None]

    def chord(X, d):
        lo = np.full(len(X), np.inf)
        hi = np.full(len(X), -np.inf)
        for k in range(3):
            t = np.einsum("mc,mc->m", u, X[:, k])
            on = d[:, k] == 0
            lo = np.where(on, np.minimum(lo, t), lo)
            hi = np.where(on, np.maximum(hi, t), hi)
            m = (k + 1) % 3
            cut = d[:, k] * d[:, m] < 0
            w = np.where(cut, d[:, k] / np.where(cut, d[:, k] - d[:, m], 1.0), 0.0)
            t = np.einsum("mc,mc->m", u, X[:, k] + (X[:, m] - X[:, k]) * w[:, None])
            lo = np.where(cut, np.minimum(lo, t), lo)
            hi = np.where(cut, np.maximum(hi, t), hi)
        return lo, hi

    lo1, hi1 = chord(P, dP)
    lo2, hi2 = chord(Q, dQ)
    hit_cross = straddle & (np.minimum(hi1, hi2) - np.maximum(lo1, lo2) > eps)
    hit = hit_coplanar | hit_cross
    return set(zip(ii[hit].tolist(), jj[hit].tolist(), strict=True)), set(np.flatnonzero(bad).tolist())


def unweld(mesh: Mesh, rng, fraction: float = 1.0) -> Mesh:
    """The same surface with unwelded copies: a `fraction` of the faces get private copies of
    their corners (bit-identical positions under new vertex ids, as at UV seams), and every
    exactly-zero coordinate of a copy becomes -0.0."""
    positions = [mesh.positions]
    faces = mesh.faces.copy()
    split = np.flatnonzero(rng.random(mesh.n_faces) < fraction)
    copies = mesh.positions[mesh.faces[split]].reshape(-1, 3).copy()
    copies[copies == 0.0] = -0.0
    positions.append(copies)
    faces[split] = mesh.n_vertices + np.arange(3 * len(split)).reshape(-1, 3)
    return Mesh(np.concatenate(positions), faces, name=mesh.name + "_unwelded")


def crumpled_grid(rng, segments: int = 10, noise: float = 0.7) -> Mesh:
    """A grid whose vertices are jittered in 3-D by `noise` × its spacing: many neighbouring faces
    (sharing a vertex or an edge) and a few distant ones cross."""
    grid = procedural.plane(1.0, segments)
    jitter = noise / segments * rng.uniform(-1.0, 1.0, size=grid.positions.shape)
    return grid.replace(positions=grid.positions + jitter)


def triangle_soup(rng, n: int = 150, size: float = 0.3) -> Mesh:
    """`n` random triangles of about `size` in the unit cube, no shared vertices."""
    centers = rng.uniform(0.0, 1.0, size=(n, 1, 3))
    return tris(*(centers + size * rng.normal(size=(n, 3, 3))))


def assert_same_report(a, b):
    np.testing.assert_array_equal(a.face_flags, b.face_flags)
    np.testing.assert_array_equal(a.pairs, b.pairs)
    np.testing.assert_array_equal(a.partner_counts, b.partner_counts)
    assert a.n_intersecting_faces == b.n_intersecting_faces
    assert a.n_candidate_pairs == b.n_candidate_pairs


# ------------------------------------------------------------------------------ constructed
def test_sphere_at_rest_is_clean(device):
    sphere = procedural.uv_sphere(1.0, 12, 24)
    report = check_self_intersections(sphere, reference=sphere, device=device)
    assert report.clean
    assert report.pairs.shape == (0, 2)
    assert report.n_intersecting_faces == 0
    assert report.n_candidate_pairs > sphere.n_faces  # the broad phase did see the neighbours
    # a full triangle soup of it (every adjacency only through bit-identical positions) too
    soup = Mesh(sphere.corner_positions().reshape(-1, 3), np.arange(3 * sphere.n_faces).reshape(-1, 3))
    assert check_self_intersections(soup, device=device).clean


def test_sphere_pushed_in_beyond_its_radius_is_flipped_everywhere(device):
    """d = −1.5 R along the normals maps the sphere (nearly) to −0.5·x: an embedded, everted
    sphere. No face intersects another and every face keeps its normal *vector*, but every face
    went through a point collapse: all faces are FLIPPED (det J > 0, tr J < 0), none INTERSECTING."""
    sphere = procedural.uv_sphere(1.0, 12, 24)
    prediction = predict_folds(sphere, np.full(sphere.n_vertices, -1.5))
    pushed = sphere.replace(positions=prediction.displaced_positions())
    n0 = sphere.face_normals()
    assert np.all(np.einsum("ij,ij->i", pushed.face_normals(), n0) > 0)  # the naive test sees nothing
    report = check_self_intersections(pushed, reference=sphere, device=device)
    assert flagged(report, FLIPPED) == set(range(sphere.n_faces))
    assert flagged(report, INTERSECTING) == set()
    assert np.all(prediction.folds_at(1.0))


def test_folded_spike_exact_faces(device):
    rest, folded = spike(False), spike(True)
    assert check_self_intersections(rest, reference=rest, device=device).clean
    report = check_self_intersections(folded, reference=rest, device=device)
    assert flagged(report, INTERSECTING) == strip_faces(4) | strip_faces(5) | strip_faces(6) | strip_faces(9)
    assert flagged(report, FLIPPED) == strip_faces(4) | strip_faces(5)
    assert flagged(report, DEGENERATE) == set()
    # every intersecting pair joins the tip (strips 4, 5) to the wall (6) or the plane (9)
    tip = strip_faces(4) | strip_faces(5)
    assert all((a in tip) != (b in tip) for a, b in report.pairs)
    data = report.to_json()
    assert data["intersecting_faces"] == sorted(flagged(report, INTERSECTING))
    assert data["pairs"] == report.pairs.tolist()
    assert data["n_pairs"] == len(report.pairs) > 0


def test_channel_walls_pushed_together_detected_not_predicted(device):
    mesh = channel()
    d = channel_displacement(mesh)
    prediction = predict_folds(mesh, d)
    assert not prediction.curvature_folds.any()  # flat walls: 1 + d·κ = 1 everywhere
    assert not prediction.folds_at(1.0).any()  # no face folds locally either
    assert np.isinf(prediction.largest_safe_strength)
    moved = mesh.replace(positions=prediction.displaced_positions())
    report = check_self_intersections(moved, reference=mesh, device=device)
    assert flagged(report, INTERSECTING) == strip_faces(2) | strip_faces(17)
    assert flagged(report, FLIPPED) == set()
    # half the push keeps a gap: clean
    half = mesh.replace(positions=prediction.displaced_positions(0.5))
    assert check_self_intersections(half, reference=mesh, device=device).clean


def test_pair_buffer_overflow_reruns(device):
    mesh = channel()
    moved = mesh.replace(positions=predict_folds(mesh, channel_displacement(mesh)).displaced_positions())
    full = check_self_intersections(moved, device=device)
    small = check_self_intersections(moved, device=device, pair_capacity=1)
    assert len(full.pairs) > 1
    assert small.timings["reruns"] == 1
    np.testing.assert_array_equal(small.pairs, full.pairs)
    np.testing.assert_array_equal(small.face_flags, full.face_flags)


def test_edge_neighbours_touch_but_do_not_intersect(device):
    v0, v1 = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    apex = (0.3, 0.8, 0.0)
    for angle in (np.pi, np.pi / 2, 0.2, 1e-4, 1e-7):  # dihedral angle between the two faces
        other = (0.6, 0.9 * np.cos(angle), 0.9 * np.sin(angle))
        report = check_self_intersections(tris((v0, v1, apex), (v1, v0, other)), device=device)
        assert report.clean, angle
    # exactly folded back onto its neighbour: coplanar, apexes on the same side → overlap
    report = check_self_intersections(tris((v0, v1, apex), (v1, v0, (0.6, 0.9, 0.0))), device=device)
    assert pair_set(report) == {(0, 1)}
    # touching along part of an edge without sharing vertices (T-junction), coplanar or not
    big = ((0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    for third in ((1.0, -1.0, 0.0), (1.0, -1.0, 1.0), (1.0, 1.0, 1.0)):
        report = check_self_intersections(tris(big, ((0.5, 0.0, 0.0), (1.5, 0.0, 0.0), third)), device=device)
        assert report.clean, third
    # a flat grid, rotated off the axes (near-coplanar rounding everywhere): clean; so is any
    # height field over it (a graph is embedded), however small its relief
    plane = procedural.plane(2.0, 8)
    q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    noise = np.random.default_rng(4).uniform(-1.0, 1.0, plane.n_vertices)
    for relief in (0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-3):
        pos = plane.positions + relief * noise[:, None] * [0.0, 0.0, 1.0]
        rotated = plane.replace(positions=pos @ q.T + 0.3)
        assert check_self_intersections(rotated, device=device).clean, relief


def test_vertex_neighbours_touching_vs_crossing(device):
    v = (0.0, 0.0, 0.0)
    base = (v, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    touching = [
        (v, (-1.0, 0.0, 0.5), (0.0, -1.0, 0.3)),  # only the vertex
        (v, (0.3, 0.3, 0.0), (0.2, 0.1, 1.0)),  # an edge from v lies on the face, from one side
        (v, (0.5, 0.0, 0.0), (0.5, -0.5, 0.0)),  # coplanar, touching along a boundary segment
        (v, (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),  # coplanar, only the vertex
    ]
    for t in touching:
        assert check_self_intersections(tris(base, t), device=device).clean, t
    crossing = [
        (v, (0.3, 0.3, -0.5), (0.3, 0.3, 0.5)),  # the opposite edge stabs the face
        (v, (0.2, 0.6, -1.0), (0.6, 0.2, 1.0)),
        (v, (0.5, 0.2, 0.0), (0.2, 0.5, 0.0)),  # coplanar, inside
        (v, (0.6, 0.6, 0.0), (0.3, -0.5, 0.0)),  # coplanar, partly overlapping
        # both chords end on the same point of the hypotenuse: the open triangles still share
        # the open segment v → (0.5, 0.5, 0) (CGAL's "opposite edge hits the face" agrees)
        (v, (0.5, 0.5, -1.0), (0.5, 0.5, 1.0)),
    ]
    for t in crossing:
        report = check_self_intersections(tris(base, t), device=device)
        assert pair_set(report) == {(0, 1)}, t
        assert flagged(report, INTERSECTING) == {0, 1}


def test_duplicate_and_degenerate_faces(device):
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.2, 0.2, -1], [0.4, 0.4, 1], [0.3, 0.3, 0]])
    seam = np.concatenate([pos, pos[:3]])  # vertices 7, 8, 9 are copies of 0, 1, 2
    faces = np.array(
        [
            [0, 1, 2],
            [1, 3, 2],
            [0, 1, 2],  # duplicate of face 0
            [0, 2, 1],  # duplicate of face 0, reversed
            [4, 5, 6],  # collinear: degenerate (and it pierces face 0, ignored)
            [7, 8, 9],  # the same triangle through UV-seam copies
        ]
    )
    report = check_self_intersections(Mesh(seam, faces), device=device)
    assert pair_set(report) == {(0, 2), (0, 3), (0, 5), (2, 3), (2, 5), (3, 5)}
    assert flagged(report, DEGENERATE) == {4}
    assert flagged(report, INTERSECTING) == {0, 2, 3, 5}
    assert report.partner_counts.tolist() == [3, 0, 3, 3, 0, 3]


def test_scale_independence(device, rng):
    mesh = spike(True)
    ipos, faces, _ = random_case(rng, "float")
    soup = Mesh(ipos * 2.0**-20, faces)
    for m in (mesh, soup):
        ref = check_self_intersections(m, device=device)
        for s in (1e-3, 1e3):
            scaled = check_self_intersections(m.replace(positions=m.positions * s), device=device)
            np.testing.assert_array_equal(scaled.face_flags, ref.face_flags)
            np.testing.assert_array_equal(scaled.pairs, ref.pairs)


@pytest.mark.parametrize("kind", ["lattice", "planar", "float", "seam"])
def test_agrees_with_exact_oracle(device, kind):
    rng = np.random.default_rng({"lattice": 1, "planar": 2, "float": 3, "seam": 4}[kind])
    n_pairs = n_hits = 0
    for _ in range(12):
        ipos, faces, scale = random_case(rng, kind)
        expected, bad = oracle(ipos, faces)
        report = check_self_intersections(Mesh(ipos * scale, faces), device=device)
        assert pair_set(report) == expected
        assert flagged(report, DEGENERATE) == bad
        n_pairs += len(faces) * (len(faces) - 1) // 2
        n_hits += len(expected)
    assert 0 < n_hits < n_pairs  # the cases mix crossing and non-crossing pairs


def test_folded_displacement_agrees_with_oracle(device):
    """A real fold: a bumpy sphere offset by 0.6 along its smooth normals (its valleys fold)."""
    base = procedural.bumpy_sphere(16, 32, amplitude=0.1, frequency=6)
    prediction = predict_folds(base, np.full(base.n_vertices, 0.6))
    moved = base.replace(positions=prediction.displaced_positions())
    report = check_self_intersections(moved, reference=base, device=device)
    fractions = [[Fraction(float(x)) for x in p] for p in moved.positions]
    den = max(f.denominator for p in fractions for f in p)  # exact integer image of the floats
    ipos = np.array([[int(f * den) for f in p] for p in fractions], dtype=object)
    expected, bad = oracle(ipos, moved.faces)
    assert len(expected) > 10 and not bad
    assert pair_set(report) == expected
    # along a linear path the per-face predictor and the FLIPPED test are the same criterion
    assert flagged(report, FLIPPED) == set(np.flatnonzero(prediction.folds_at(1.0)).tolist())


def test_unwelded_seam_copies_give_the_welded_report(device, rng):
    """Topology is by position: corners copied under new vertex ids (UV seams), with -0.0 where
    the welded mesh has +0.0, give exactly the report of the welded mesh: pairs, flags (FLIPPED
    and DEGENERATE included), partner counts and even the candidate count."""
    rest, folded = spike(False), spike(True)
    assert np.any(folded.positions == 0.0)  # the plane z = 0 and the wall x = 0: signed zeros below
    # a degenerate face through two vertex ids at one position (+0.0 vs -0.0 in the copy)
    pos = np.concatenate([folded.positions, [[0.5, 0.5, 0.0]], [[0.5, 0.5, -0.0]], [[0.0, 0.7, 0.3]]])
    rest_pos = np.concatenate([rest.positions, pos[-3:]])
    v = folded.n_vertices
    faces = np.concatenate([folded.faces, [[v, v + 1, v + 2]]])
    welded_mesh, welded_rest = Mesh(pos, faces), Mesh(rest_pos, faces)
    for fraction in (0.5, 1.0):
        r = np.random.default_rng(int(fraction * 10))
        seam = unweld(welded_mesh, r, fraction)
        seam_rest = Mesh(
            unweld(welded_rest, np.random.default_rng(int(fraction * 10)), fraction).positions, seam.faces
        )
        assert np.signbit(seam.positions[seam.positions == 0.0]).any()
        expected = check_self_intersections(welded_mesh, reference=welded_rest, device=device)
        report = check_self_intersections(seam, reference=seam_rest, device=device)
        assert_same_report(report, expected)
        assert len(report.pairs) > 0 and report.flipped_faces.size > 0
        assert flagged(report, DEGENERATE) == {welded_mesh.n_faces - 1}
        # and the weld of the unwelded mesh (what the check used to do on the host) agrees too
        upos, inverse = weld_positions(seam.positions)
        assert_same_report(
            check_self_intersections(Mesh(upos, inverse[seam.faces]), device=device),
            check_self_intersections(seam, device=device),
        )
    # a whole triangle soup of a crumpled grid (every adjacency only by position)
    grid = crumpled_grid(rng)
    assert_same_report(
        check_self_intersections(unweld(grid, rng), device=device),
        check_self_intersections(grid, device=device),
    )


def test_shared_corners_by_position(device):
    """The narrow phase's topology is by position (`kernels.intersect.shared_corners`): equal
    float64 positions are one vertex whatever their ids, -0.0 == +0.0, nearest neighbours of a
    position are not."""
    import warp as wp

    from warpbump.kernels import intersect as kern

    @wp.kernel
    def masks(p: wp.array(dtype=wp.vec3d), out: wp.array(dtype=wp.vec2i)):
        t = wp.tid()
        out[t] = kern.shared_corners(
            p[6 * t], p[6 * t + 1], p[6 * t + 2], p[6 * t + 3], p[6 * t + 4], p[6 * t + 5]
        )

    a, b, c = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]
    neg = [-0.0, 0.0, -0.0]  # the same position as a
    nudged = [np.nextafter(0.0, 1.0), 0.0, 0.0]  # the next double after a: another position
    far = [0.3, 0.3, 1.0]
    cases = {
        "none": ([a, b, c], [far, [1.0, 1.0, 1.0], [2.0, 0.0, 1.0]], (0, 0)),
        "vertex": ([a, b, c], [far, [2.0, 0.0, 1.0], neg], (0b001, 0b100)),
        "edge, other winding": ([a, b, c], [c, b, far], (0b110, 0b011)),
        "duplicate, rotated": ([a, b, c], [b, c, neg], (0b111, 0b111)),
        "next double is not shared": ([a, b, c], [nudged, far, [2.0, 0.0, 1.0]], (0, 0)),
    }
    points = np.array([p for first, second, _ in cases.values() for p in first + second], dtype=np.float64)
    out = wp.empty(len(cases), dtype=wp.vec2i, device=device)
    wp.launch(
        masks,
        dim=len(cases),
        inputs=[wp.array(points, dtype=wp.vec3d, device=device)],
        outputs=[out],
        device=device,
    )
    for (name, (_, _, expected)), got in zip(cases.items(), out.numpy().tolist(), strict=True):
        assert tuple(got) == expected, name


@pytest.mark.parametrize("kind", ["crumpled_grid", "crumpled_grid_seams", "soup"])
def test_agrees_with_float64_numpy_oracle(device, kind):
    """Hundreds of faces, every pair checked by the vectorised float64 oracle (`numpy_oracle`);
    pairs whose oracle decision changes between tolerances 1e-10 and 1e-7 (near-touching) are
    left out — there must be few."""
    rng = np.random.default_rng({"crumpled_grid": 5, "crumpled_grid_seams": 6, "soup": 7}[kind])
    mesh = triangle_soup(rng) if kind == "soup" else crumpled_grid(rng)
    if kind == "crumpled_grid_seams":
        mesh = unweld(mesh, rng, 0.5)
    expected, bad = numpy_oracle(mesh.positions, mesh.faces)
    loose, _ = numpy_oracle(mesh.positions, mesh.faces, tol=1e-7)
    ambiguous = expected ^ loose
    report = check_self_intersections(mesh, device=device)
    assert flagged(report, DEGENERATE) == bad
    found = pair_set(report)
    assert len(ambiguous) <= 2
    assert found - ambiguous == expected - ambiguous
    n_pairs = mesh.n_faces * (mesh.n_faces - 1) // 2
    assert 20 < len(expected) < n_pairs // 10  # many hits, many misses
    if kind != "soup":  # hits between faces sharing a position (the vertex rule) and not
        _, inverse = weld_positions(mesh.positions)
        welded = inverse[mesh.faces]
        shared = sum(len(set(welded[a]) & set(welded[b])) > 0 for a, b in expected)
        assert 5 <= shared <= len(expected) - 5


def test_numpy_oracle_agrees_with_exact_oracle():
    rng = np.random.default_rng(8)
    for kind in ("lattice", "planar", "float", "seam"):
        for _ in range(4):
            ipos, faces, scale = random_case(rng, kind)
            pairs, bad = numpy_oracle(ipos * scale, faces)
            assert (pairs, bad) == oracle(ipos, faces), kind


def test_bvh_constructors_agree(device):
    mesh = spike(True)
    default = check_self_intersections(mesh, reference=spike(False), device=device)
    assert default.bvh_constructor == ("sah" if device == "cpu" else "lbvh")
    for constructor in BVH_CONSTRUCTORS:
        for leaf in (None, 1, 8):
            try:
                report = check_self_intersections(
                    mesh,
                    reference=spike(False),
                    device=device,
                    bvh_constructor=constructor,
                    bvh_leaf_size=leaf,
                )
            except InputError as exc:  # a Warp build without cuBQL: a clear error, nothing else
                assert constructor == "cubql" and "cubql" in str(exc)
                continue
            assert_same_report(report, default)
            expected = "sah" if (constructor == "lbvh" and device == "cpu") else constructor
            assert report.bvh_constructor == expected
    with pytest.raises(InputError, match="bvh_constructor"):
        check_self_intersections(mesh, device=device, bvh_constructor="octree")
    with pytest.raises(InputError, match="bvh_leaf_size"):
        check_self_intersections(mesh, device=device, bvh_leaf_size=0)


def test_bvh_build_failure_is_an_input_error(device, monkeypatch):
    import warp as wp

    def no_cubql(*args, **kwargs):
        raise RuntimeError("Failed to create mesh: cuBQL support was not compiled in")

    monkeypatch.setattr(wp, "Mesh", no_cubql)
    with pytest.raises(InputError, match=r"cubql.*lack cuBQL"):
        check_self_intersections(spike(True), device=device, bvh_constructor="cubql")


def test_pair_searches_agree_and_windows(device, rng, monkeypatch):
    """Fused and split search find the same pairs and count the same candidates, also when the
    split search's candidates are gathered in windows that end inside a face's candidates."""
    soup = triangle_soup(rng, 300, 0.08)
    fused = check_self_intersections(soup, device=device, pair_search="fused")
    split = check_self_intersections(soup, device=device, pair_search="split")
    assert fused.pair_search == "fused" and split.pair_search == "split"
    assert len(fused.pairs) > 50 and fused.n_candidate_pairs > 2 * len(fused.pairs)
    assert_same_report(split, fused)
    for window in (1, 7, 64):
        monkeypatch.setattr(intersect, "CANDIDATE_WINDOW", window)
        assert_same_report(check_self_intersections(soup, device=device, pair_search="split"), fused)
    # a pair buffer overflow in the split search re-runs it with the exact size
    small = check_self_intersections(soup, device=device, pair_search="split", pair_capacity=3)
    assert small.timings["reruns"] == 1
    assert_same_report(small, fused)
    with pytest.raises(InputError, match="pair_search"):
        check_self_intersections(soup, device=device, pair_search="brute")


def test_cpu_fused_search_in_chunks_on_threads(rng, monkeypatch):
    """On the CPU the fused search runs face chunks on a thread pool, each thread with its own
    pair buffer and counters: the merged report is the one-launch report, overflow included."""
    import warp as wp

    from warpbump.kernels import intersect as kern

    soup = triangle_soup(rng, 300, 0.08)
    whole = check_self_intersections(soup, device="cpu", pair_search="fused")
    assert len(whole.pairs) > 50
    launches = []
    launch = wp.launch

    def spy(kernel, *args, **kwargs):
        if kernel is kern.find_intersecting_pairs:
            launches.append((kwargs["dim"], kwargs["inputs"][-1]))
        return launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", spy)
    monkeypatch.setattr(intersect, "CPU_CHUNK_FACES", 7)
    chunked = check_self_intersections(soup, device="cpu", pair_search="fused", threads=3)
    assert_same_report(chunked, whole)
    # every face in exactly one chunk
    assert sorted(first for _, first in launches) == list(range(0, 300, 7))
    assert sum(dim for dim, _ in launches) == 300
    # a full buffer in some thread: the total exceeds the capacity, the check re-runs once
    small = check_self_intersections(soup, device="cpu", pair_search="fused", pair_capacity=20, threads=3)
    assert small.timings["reruns"] == 1
    assert_same_report(small, whole)
    # one thread: one launch over every face
    launches.clear()
    assert_same_report(check_self_intersections(soup, device="cpu", pair_search="fused", threads=1), whole)
    assert launches == [(300, 0)]
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(InputError, match="threads"):
            check_self_intersections(soup, device="cpu", threads=bad)


def test_merging_thread_pairs_skips_threads_that_found_none():
    """A pool thread that found no pair contributes nothing: Warp's `wp.copy(count=0)` would
    copy its whole buffer (and fail past the first thread's pairs)."""
    import warp as wp

    def buffer(rows, tested):
        pairs = wp.array(np.array(rows + [(9, 9)] * (8 - len(rows)), np.int32), dtype=wp.vec2i, device="cpu")
        return pairs, wp.array(np.array([len(rows), tested], np.int64), device="cpu")

    pairs = wp.zeros(8, dtype=wp.vec2i, device="cpu")
    counters = wp.zeros(2, dtype=wp.int64, device="cpu")
    buffers = [buffer([(1, 2), (3, 4)], 5), buffer([], 7), buffer([(5, 6)], 1)]
    intersect.merge_thread_pairs(buffers, pairs, counters)
    assert counters.numpy().tolist() == [3, 13]
    assert pairs.numpy()[:3].tolist() == [[1, 2], [3, 4], [5, 6]]


def test_timings_phases(device):
    report = check_self_intersections(spike(True), reference=spike(False), device=device)
    assert set(report.timings) == {"upload", "prepare", "bvh", "pairs", "host", "reruns"}
    phases = sum(v for k, v in report.timings.items() if k != "reruns")
    assert all(report.timings[k] >= 0 for k in report.timings)
    assert phases == pytest.approx(report.seconds, rel=1e-6, abs=1e-6)
    assert report.to_json()["timings"] == report.timings


def test_oracle_sanity():
    # the oracle itself on textbook cases
    t = [(0, 0, 0), (4, 0, 0), (0, 4, 0)]
    assert not oracle_pair(t, [(1, 1, 0), (2, 1, 3), (1, 2, 3)])  # a vertex resting on the face
    assert not oracle_pair(t, [(2, 2, -1), (2, 2, 1), (5, 5, 0)])  # chords meet at one point only
    assert oracle_pair(t, [(1, 1, -1), (1, 1, 1), (3, 3, 1)])  # chord (1,1)-(2,2) inside
    assert oracle_pair(t, [(1, 1, -1), (1, 1, 1), (5, -1, 0)])
    assert oracle_pair(t, [(1, 1, 0), (2, 1, 0), (1, 2, 0)])  # coplanar inside
    assert not oracle_pair(t, [(4, 0, 0), (0, 4, 0), (4, 4, 0)])  # shared edge, other side
    assert oracle_pair(t, t)


# ------------------------------------------------------------------------------- prediction
def test_sphere_critical_strength_and_curvature():
    r = 2.0
    sphere = procedural.uv_sphere(r, 24, 48)
    kappa = principal_curvatures(sphere)
    np.testing.assert_allclose(kappa, 1.0 / r, rtol=0.03)
    for d in (-0.5, -3.0):
        p = predict_folds(sphere, np.full(sphere.n_vertices, d))
        # tessellation tolerance: the smooth normals deviate from radial by O(h²)
        np.testing.assert_allclose(p.critical_strength, r / abs(d), rtol=0.03)
        assert p.largest_safe_strength == pytest.approx(r / abs(d), rel=0.03)
        assert np.array_equal(p.folds_at(1.0), np.full(sphere.n_faces, abs(d) > r))
        assert np.array_equal(p.curvature_folds, np.full(sphere.n_vertices, abs(d) > r))
        np.testing.assert_allclose(p.vertex_critical_strength, r / abs(d), rtol=0.03)
        assert (p.face_flags(1.0) != 0).sum() == (sphere.n_faces if abs(d) > r else 0)
    p = predict_folds(sphere, np.full(sphere.n_vertices, 5.0))
    assert np.isinf(p.largest_safe_strength) and not p.folds_at(1e6).any()
    assert not p.curvature_folds_at(1e6).any()
    assert p.to_json()["largest_safe_strength"] is None


def test_critical_strength_is_the_first_root_of_the_quadratic(rng):
    rest = rng.normal(size=(400, 3, 3))
    offsets = rng.normal(size=(400, 3, 3))
    crit = face_critical_strength(rest, offsets)
    e1, e2 = rest[:, 1] - rest[:, 0], rest[:, 2] - rest[:, 0]
    f1, f2 = offsets[:, 1] - offsets[:, 0], offsets[:, 2] - offsets[:, 0]
    n0 = np.cross(e1, e2)
    a = np.einsum("ij,ij->i", n0, n0)
    b = np.einsum("ij,ij->i", np.cross(e1, f2) + np.cross(f1, e2), n0)
    c = np.einsum("ij,ij->i", np.cross(f1, f2), n0)
    n_real = 0
    for k in range(len(rest)):
        roots = np.roots([c[k], b[k], a[k]])
        if np.all(np.isreal(roots)):
            positive = roots.real[roots.real > 0]
            expected = positive.min() if len(positive) else np.inf
            assert crit[k] == pytest.approx(expected, rel=1e-9)
            n_real += 1
        elif b[k] < 0:  # complex pair: both real parts vanish at s = −2a/b
            assert crit[k] == pytest.approx(-2 * a[k] / b[k], rel=1e-9)
        else:
            assert np.isinf(crit[k])
    assert n_real > 200


def test_input_validation(device):
    sphere = procedural.uv_sphere(1.0, 4, 8)
    with pytest.raises(InputError):
        check_self_intersections("mesh", device=device)
    with pytest.raises(InputError):
        check_self_intersections(sphere, reference=procedural.plane(1.0, 2), device=device)
    with pytest.raises(InputError):
        check_self_intersections(sphere, device=device, pair_capacity=0)
    with pytest.raises(InputError):
        check_self_intersections(sphere, device="no-such-device")
    with pytest.raises(InputError):
        predict_folds(sphere, np.zeros(sphere.n_vertices + 1))
    with pytest.raises(InputError):
        predict_folds(sphere, np.full(sphere.n_vertices, np.nan))
    with pytest.raises(InputError):
        predict_folds(np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(InputError):
        principal_curvatures(None)
