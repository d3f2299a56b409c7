"""Fold prediction for a normal displacement, before anything is displaced: the exact per-face
critical strength (when the displaced face first degenerates) and, as a cross-check, the
continuous criterion 1 + d·κ ≤ 0 from estimated principal curvatures (research: selfintersect.md §4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.mesh import Mesh, weld_positions
from ..types import InputError, IntersectionFlag
from .intersect import DEGENERATE_RELATIVE_AREA


def _degenerate(corners: np.ndarray) -> np.ndarray:
    """(F,) bool: twice the area ≤ DEGENERATE_RELATIVE_AREA · (longest edge)² (the kernel's test)."""
    e0 = corners[:, 1] - corners[:, 0]
    e1 = corners[:, 2] - corners[:, 1]
    e2 = corners[:, 0] - corners[:, 2]
    lmax = np.maximum(
        np.maximum(np.einsum("ij,ij->i", e0, e0), np.einsum("ij,ij->i", e1, e1)),
        np.einsum("ij,ij->i", e2, e2),
    )
    twice_area = np.linalg.norm(np.cross(e0, corners[:, 2] - corners[:, 0]), axis=1)
    return (lmax <= 0.0) | (twice_area <= DEGENERATE_RELATIVE_AREA * lmax)


# ----------------------------------------------------------------------------- prediction
@dataclass(eq=False)
class FoldPrediction:
    """What `predict_folds` predicts for ``base + s · displacement · normal``.

    Attributes:
        base: the undisplaced mesh.
        displacement: (V,) signed displacement per vertex along `normals`, mesh units.
        normals: (V, 3) unit displacement directions: angle-weighted smooth normals per welded
            position (`Mesh.vertex_normals` after `weld_positions`, as `warpbump.displacement.displace` uses).
        critical_strength: (F,) smallest strength s > 0 at which the displaced face folds (see
            `face_critical_strength`); inf for faces that never fold (and degenerate faces).
        largest_safe_strength: min of `critical_strength` (inf when no face ever folds): every
            strength below it is fold-free face by face.
        principal_curvatures: (V, 2) (κ_max, κ_min) of the base (`principal_curvatures`).
        vertex_critical_strength: (V,) smallest s > 0 with 1 + s·d·κ ≤ 0 for a principal κ
            (the continuous criterion), inf where none.
        degenerate_faces: (F,) bool faces of the base with (relatively) zero area.
    """

    base: Mesh
    displacement: np.ndarray
    normals: np.ndarray
    critical_strength: np.ndarray
    largest_safe_strength: float
    principal_curvatures: np.ndarray
    vertex_critical_strength: np.ndarray
    degenerate_faces: np.ndarray

    def folds_at(self, s: float = 1.0) -> np.ndarray:
        """(F,) bool: faces whose critical strength is ≤ s (the face has folded by strength s)."""
        return self.critical_strength <= float(s)

    def curvature_folds_at(self, s: float = 1.0) -> np.ndarray:
        """(V,) bool: 1 + s·d·κ ≤ 0 for some principal curvature κ of the vertex."""
        return self.vertex_critical_strength <= float(s)

    @property
    def curvature_folds(self) -> np.ndarray:
        """(V,) bool: the continuous criterion at s = 1 (positive d folds concave regions,
        negative d convex ones)."""
        return self.curvature_folds_at(1.0)

    def curvature_margin(self, s: float = 1.0) -> np.ndarray:
        """(V,) min over the principal curvatures of 1 + s·d·κ (≤ 0: fold)."""
        d = float(s) * self.displacement[:, None]
        return (1.0 + d * self.principal_curvatures).min(axis=1)

    def face_flags(self, s: float = 1.0) -> np.ndarray:
        """(F,) uint8 with PREDICTED_FOLD on the faces that fold by strength s (OR it into
        `IntersectionReport.face_flags` to draw both)."""
        return np.where(self.folds_at(s), np.uint8(IntersectionFlag.PREDICTED_FOLD), np.uint8(0))

    def displaced_positions(self, s: float = 1.0) -> np.ndarray:
        """(V, 3) base positions moved by s · displacement along the normals."""
        return self.base.positions + float(s) * self.displacement[:, None] * self.normals

    def to_json(self, s: float = 1.0) -> dict:
        folds = self.folds_at(s)
        return {
            "strength": float(s),
            "largest_safe_strength": _json_float(self.largest_safe_strength),
            "n_predicted_fold_faces": int(np.count_nonzero(folds)),
            "predicted_fold_faces": np.flatnonzero(folds).tolist(),
            "n_curvature_fold_vertices": int(np.count_nonzero(self.curvature_folds_at(s))),
        }


def predict_folds(base: Mesh, displacement: np.ndarray) -> FoldPrediction:
    """Predict where ``base`` folds when each vertex moves by ``displacement`` (V,) along its
    smooth normal (mesh units; scaled by a strength s in the queries).

    Per face, the exact discrete criterion (`face_critical_strength`); per vertex, the continuous
    one, 1 + s·d·κ ≤ 0, from `principal_curvatures`. Neither sees global collisions (two sheets
    meeting across a gap): that takes `check_self_intersections` on the displaced mesh.

    Raises:
        InputError: not a Mesh, or a displacement that is not (V,) finite numbers.
    """
    if not isinstance(base, Mesh):
        raise InputError(f"predict_folds needs a Mesh, got {type(base).__name__}")
    try:
        d = np.asarray(displacement, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"displacement must be a numeric array: {exc}") from None
    if d.shape != (base.n_vertices,):
        raise InputError(
            f"displacement must have shape ({base.n_vertices},) (one value per vertex), got {d.shape}"
        )
    if not np.isfinite(d).all():
        raise InputError("displacement has NaN or infinite values")

    welded, inverse = weld_positions(base.positions)
    wfaces = inverse[base.faces]
    normals_w = Mesh(welded, wfaces, name=base.name).vertex_normals()
    normals = normals_w[inverse]
    offsets = d[:, None] * normals
    critical = face_critical_strength(base.corner_positions(), offsets[base.faces])
    degenerate = _degenerate(base.corner_positions())
    critical[degenerate] = np.inf
    kappa = _principal_curvatures_welded(welded, wfaces, normals_w)[inverse]
    # the continuous criterion: 1 + s d κ = 0 at s = −1/(d κ) for d κ < 0
    dk = (d[:, None] * kappa).min(axis=1)
    with np.errstate(divide="ignore"):
        vertex_critical = np.where(dk < 0.0, -1.0 / np.where(dk < 0.0, dk, -1.0), np.inf)
    largest = float(critical.min()) if len(critical) else math.inf
    return FoldPrediction(
        base=base,
        displacement=d,
        normals=normals,
        critical_strength=critical,
        largest_safe_strength=largest,
        principal_curvatures=kappa,
        vertex_critical_strength=vertex_critical,
        degenerate_faces=degenerate,
    )


def face_critical_strength(rest: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F,) critical strength of each face with rest corners `rest` (F, 3, 3) moving by
    s · `offsets` (F, 3, 3).

    With e₁ = p₁ − p₀, e₂ = p₂ − p₀, f₁ = d₁ − d₀, f₂ = d₂ − d₀ the displaced normal is
    N(s) = (e₁ + s f₁) × (e₂ + s f₂) and N(s)·N₀ = a + b s + c s², a = |N₀|² (research §4.2).
    In tangential form N(s)·N₀ / a = det(I + s G), G the face's 2×2 displacement gradient with
    tr G = b/a and det G = c/a; its eigenvalues μ are the discrete d·κ. The face folds when an
    eigenvalue 1 + s μ of I + s G reaches 0, so the critical strength is −1/min Re(μ) (inf when
    min Re(μ) ≥ 0):

    * real μ (the generic case): exactly the smallest positive root of N(s)·N₀ = 0, where the
      displaced normal turns 90° against the rest normal;
    * complex μ (N(s)·N₀ has no real root: the face shrinks while rotating, e.g. a pole cap of a
      tessellated sphere collapsing through its centre): s = −2a/b, where both eigenvalues'
      real parts vanish; this continues the double root of an exact point collapse (a sphere of
      radius R under d = −R has N(s)·N₀ = a (1 − s)², critical strength 1).

    Degenerate rest faces (a = 0) get inf.
    """
    rest = np.asarray(rest, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    e1, e2 = rest[:, 1] - rest[:, 0], rest[:, 2] - rest[:, 0]
    f1, f2 = offsets[:, 1] - offsets[:, 0], offsets[:, 2] - offsets[:, 0]
    n0 = np.cross(e1, e2)
    a = np.einsum("ij,ij->i", n0, n0)
    b = np.einsum("ij,ij->i", np.cross(e1, f2) + np.cross(f1, e2), n0)
    c = np.einsum("ij,ij->i", np.cross(f1, f2), n0)
    ok = a > 0.0
    safe_a = np.where(ok, a, 1.0)
    tr, det = b / safe_a, c / safe_a
    disc = tr * tr - 4.0 * det
    root = np.sqrt(np.maximum(disc, 0.0))
    big = 0.5 * (tr + np.copysign(root, tr))  # the larger-magnitude eigenvalue (no cancellation)
    small = np.divide(det, big, out=np.zeros_like(big), where=big != 0.0)
    mu = np.where(disc >= 0.0, np.minimum(big, small), 0.5 * tr)
    with np.errstate(divide="ignore"):
        critical = np.where(ok & (mu < 0.0), -1.0 / np.where(mu < 0.0, mu, -1.0), np.inf)
    return critical


def principal_curvatures(mesh: Mesh) -> np.ndarray:
    """(V, 2) principal curvatures (κ_max, κ_min) per vertex, sign convention n_u = W x_u with
    the mesh's (winding) normals: a sphere with outward normals has κ = +1/R.

    Estimator: Rusinkiewicz 2004's per-face shape operator, fitted by least squares to the
    differences of the smooth vertex normals along the face's three edges, expressed as a 3-D
    tensor and averaged into each vertex with weight (face area / 3), then restricted to the
    vertex's tangent plane (projection instead of Rusinkiewicz's frame rotation: the difference is
    second order in the angle between face and vertex normal). Computed on welded positions.
    """
    if not isinstance(mesh, Mesh):
        raise InputError(f"principal_curvatures needs a Mesh, got {type(mesh).__name__}")
    welded, inverse = weld_positions(mesh.positions)
    wfaces = inverse[mesh.faces]
    normals = Mesh(welded, wfaces, name=mesh.name).vertex_normals()
    return _principal_curvatures_welded(welded, wfaces, normals)[inverse]


def _principal_curvatures_welded(points: np.ndarray, faces: np.ndarray, normals: np.ndarray) -> np.ndarray:
    p0, p1, p2 = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    corners = (p0, p1, p2)
    vn = (normals[faces[:, 0]], normals[faces[:, 1]], normals[faces[:, 2]])
    fn = np.cross(p1 - p0, p2 - p0)
    twice_area = np.sqrt(_rowdot(fn, fn))
    ok = ~_degenerate(np.stack(corners, axis=1))
    w = fn / np.where(ok, twice_area, 1.0)[:, None]
    u = p1 - p0
    u /= np.maximum(np.sqrt(_rowdot(u, u)), np.finfo(np.float64).tiny)[:, None]
    v = np.cross(w, u)
    # least squares for the face's second fundamental form (e, f; f, g) in the frame (u, v):
    # per edge, (eu, ev, 0)·(e, f, g) = Δn·u and (0, eu, ev)·(e, f, g) = Δn·v
    m00 = m01 = m11 = m12 = m22 = b0 = b1 = b2 = 0.0
    for k in range(3):
        e = corners[(k + 2) % 3] - corners[(k + 1) % 3]
        dn = vn[(k + 2) % 3] - vn[(k + 1) % 3]
        eu, ev, nu, nv = _rowdot(e, u), _rowdot(e, v), _rowdot(dn, u), _rowdot(dn, v)
        m00 = m00 + eu * eu
        m01 = m01 + eu * ev
        m11 = m11 + ev * ev + eu * eu
        m12 = m12 + eu * ev
        m22 = m22 + ev * ev
        b0 = b0 + eu * nu
        b1 = b1 + ev * nu + eu * nv
        b2 = b2 + ev * nv
    ata = np.stack([m00, m01, 0.0 * m00, m01, m11, m12, 0.0 * m00, m12, m22], axis=1).reshape(-1, 3, 3)
    atb = np.stack([b0, b1, b2], axis=1)
    ata[~ok] = np.eye(3)
    atb[~ok] = 0.0
    efg = np.linalg.solve(ata, atb[..., None])[..., 0]
    e_, f_, g_ = efg[:, 0], efg[:, 1], efg[:, 2]
    # the face tensor e·u⊗u + f·(u⊗v + v⊗u) + g·v⊗v, 6 symmetric components, times the weight
    weight = np.where(ok, twice_area / 6.0, 0.0)  # area / 3 per corner
    n_vertices = len(points)
    wsum = np.zeros(n_vertices)
    for k in range(3):
        wsum += np.bincount(faces[:, k], weights=weight, minlength=n_vertices)
    tensor = np.zeros((n_vertices, 6))
    for c, (i, j) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        comp = weight * (
            e_ * u[:, i] * u[:, j] + f_ * (u[:, i] * v[:, j] + v[:, i] * u[:, j]) + g_ * v[:, i] * v[:, j]
        )
        for k in range(3):
            tensor[:, c] += np.bincount(faces[:, k], weights=comp, minlength=n_vertices)
    tensor /= np.where(wsum > 0, wsum, 1.0)[:, None]
    sxx, syy, szz, sxy, sxz, syz = tensor.T
    # restrict to each vertex's tangent plane
    helper = np.where(np.abs(normals[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.maximum(np.sqrt(_rowdot(t1, t1)), np.finfo(np.float64).tiny)[:, None]
    t2 = np.cross(normals, t1)

    def apply(t):
        return np.stack(
            [
                sxx * t[:, 0] + sxy * t[:, 1] + sxz * t[:, 2],
                sxy * t[:, 0] + syy * t[:, 1] + syz * t[:, 2],
                sxz * t[:, 0] + syz * t[:, 1] + szz * t[:, 2],
            ],
            axis=1,
        )

    st1, st2 = apply(t1), apply(t2)
    a, c, b = _rowdot(t1, st1), _rowdot(t2, st2), _rowdot(t1, st2)
    mean = 0.5 * (a + c)
    radius = np.sqrt(0.25 * (a - c) ** 2 + b * b)
    return np.stack([mean + radius, mean - radius], axis=1)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _json_float(x: float):
    return x if math.isfinite(x) else None
