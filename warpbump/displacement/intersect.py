"""Self-intersection detection and fold prediction for (displaced) meshes.

`check_self_intersections` finds every pair of faces whose interiors meet, on a Warp device:
a BVH broad phase and a float64, scale-normalised narrow phase that decides by topology in
*welded* vertices: corners at equal positions are one vertex (bit-identical, or ±0.0), so UV-seam
copies count as shared. The device compares corner positions itself; nothing is welded on the host.
The rules (research: selfintersect.md §1.1, §2; device code in `warpbump.kernels.intersect`):

* no shared vertex: the open triangles meet (a proper crossing, or a coplanar overlap of
  positive area);
* one shared vertex: the edge opposite it on one triangle properly crosses the other triangle's
  plane, and vice versa, with both crossing chords leaving the shared vertex the same way;
* a shared edge: the triangles are coplanar and their apexes lie on the same side of the edge;
* three shared vertices: a duplicate face (either winding) — always intersecting.

Touching is never intersecting: adjacent faces meeting along their edge, faces meeting only at a
shared vertex, a vertex or edge resting on another face, coplanar faces touching along an edge.
Distances up to 1e-10 of the pair's size count as contact (`kernels.intersect.TOUCH_TOLERANCE`).
Degenerate faces (relative area below 1e-10) are flagged and left out of the pair test.

With a `reference` (the undisplaced mesh, same faces) faces are also classified FLIPPED: a face is
flipped when its in-plane map from the reference face, J (2×2, the tangential Jacobian) does not
keep both eigenvalues' real parts positive, i.e. ``not (det J > 0 and tr J > 0)``. det J < 0 is
the classic "normal points against the reference normal" (N·N₀ < 0); det J > 0 with tr J < 0 is
a face that passed through a point collapse and came out *everted* — the normal test alone
misses it (a sphere pushed in by more than its radius keeps every face normal but is inside out).

`predict_folds` predicts folds of a normal displacement before anything is displaced: the exact
per-face critical strength (when the displaced face first degenerates) and, as a cross-check, the
continuous criterion 1 + d·κ ≤ 0 from estimated principal curvatures (research §4).
"""

from __future__ import annotations

import functools
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..geometry.mesh import Mesh, weld_positions
from ..types import BVH_CONSTRUCTORS, InputError, IntersectionFlag, check_bvh_options, check_integer

__all__ = [
    "BVH_CONSTRUCTORS",
    "PAIR_SEARCHES",
    "FoldPrediction",
    "IntersectionReport",
    "check_self_intersections",
    "face_critical_strength",
    "predict_folds",
    "principal_curvatures",
]

DEGENERATE_RELATIVE_AREA = 1.0e-10  # = kernels.intersect.DEGENERATE_RELATIVE_AREA (no Warp import here)

PAIR_SEARCHES = ("fused", "split")
"""How `check_self_intersections` finds the pairs (the same pairs either way; see
`kernels.intersect`): "fused", one kernel with a thread per face doing the broad and the narrow
phase, the faster on the CPU; "split", a broad-phase pass that writes the candidate pairs and a
narrow phase with a thread per pair, whose kernels take half the fused kernel's time on an H100
(docs/benchmarks/history.md)."""

DEFAULT_PAIR_SEARCH = {"cpu": "fused", "cuda": "split"}
"""The pair search used when none is named, by device kind."""

CANDIDATE_WINDOW = 1 << 25
"""Candidate pairs held on the device at once by the split search (8 bytes each: 256 MiB);
more are gathered and tested window by window."""
CPU_CHUNK_FACES = 16384
"""Faces per launch of the fused search on the CPU, where chunks run on a thread pool (one
thread per core); a mesh of at most this many faces is searched in one launch."""
PAIR_BLOCK_DIM = 64  # threads per block of the pair kernels (fastest of 64/128/256 on an H100)
# (constructor, leaf size) of the BVH on CPU / CUDA when none is named (None: Warp's default
# leaf size). On an H100 the split search ran a little faster on LBVH leaves of 1 than of 4
# (the 1M-triangle check: 78 M triangles/s against 74-76 M/s; the counting pass 1.46 ms
# against 1.53 ms), and such a tree builds as fast.
DEFAULT_BVH = {False: ("sah", None), True: ("lbvh", 1)}


# ----------------------------------------------------------------------------- detection
@dataclass(eq=False)
class IntersectionReport:
    """What `check_self_intersections` found.

    Attributes:
        face_flags: (F,) uint8 `IntersectionFlag` bits (INTERSECTING, FLIPPED, DEGENERATE).
        pairs: (K, 2) int64 intersecting face pairs, i < j, sorted lexicographically.
        n_intersecting_faces: faces in at least one pair.
        seconds: wall time of the whole check (upload, device preparation, BVH build, kernels,
            host work).
        device: the Warp device it ran on ("cpu", "cuda:0", ...).
        partner_counts: (F,) int64 number of faces each face intersects.
        n_candidate_pairs: pairs the narrow phase tested (broad-phase survivors, each pair once).
        timings: seconds per phase: "upload" (positions, faces and reference positions to the
            device; zero-copy on the CPU), "prepare" (device kernels: bounding-box centre, float32
            BVH points, DEGENERATE/FLIPPED flags), "bvh" (the wp.Mesh build),
            "pairs" (the pair search: broad and narrow phase kernels and the read-back of their
            counts and pairs), "host" (releasing the BVH, sorting the pairs, partner counts,
            INTERSECTING flags); and "reruns" (pair-buffer overflows).
        bvh_constructor: the Warp BVH builder used ("sah", "median", "lbvh", "cubql").
        pair_search: how the pairs were found, one of `PAIR_SEARCHES`.
    """

    face_flags: np.ndarray
    pairs: np.ndarray
    n_intersecting_faces: int
    seconds: float
    device: str
    partner_counts: np.ndarray | None = None
    n_candidate_pairs: int = 0
    timings: dict = field(default_factory=dict)
    bvh_constructor: str = ""
    pair_search: str = ""

    def faces_with(self, flag: IntersectionFlag) -> np.ndarray:
        """Sorted ids of the faces that have `flag` set."""
        return np.flatnonzero((self.face_flags & np.uint8(int(flag))) != 0)

    @property
    def intersecting_faces(self) -> np.ndarray:
        return self.faces_with(IntersectionFlag.INTERSECTING)

    @property
    def flipped_faces(self) -> np.ndarray:
        return self.faces_with(IntersectionFlag.FLIPPED)

    @property
    def degenerate_faces(self) -> np.ndarray:
        return self.faces_with(IntersectionFlag.DEGENERATE)

    @property
    def clean(self) -> bool:
        """No intersecting, flipped or degenerate face."""
        return not bool(np.any(self.face_flags))

    def to_json(self) -> dict:
        """A JSON-ready dict: counts, face id lists per flag and the pair list."""
        return {
            "device": self.device,
            "seconds": self.seconds,
            "n_faces": len(self.face_flags),
            "n_intersecting_faces": int(self.n_intersecting_faces),
            "n_pairs": len(self.pairs),
            "n_flipped_faces": len(self.flipped_faces),
            "n_degenerate_faces": len(self.degenerate_faces),
            "n_candidate_pairs": int(self.n_candidate_pairs),
            "intersecting_faces": self.intersecting_faces.tolist(),
            "flipped_faces": self.flipped_faces.tolist(),
            "degenerate_faces": self.degenerate_faces.tolist(),
            "pairs": self.pairs.tolist(),
            "timings": dict(self.timings),
            "bvh_constructor": self.bvh_constructor,
            "pair_search": self.pair_search,
        }


_BOUNDS_THREADS = 65536  # grid-stride threads of the first bounds pass (enough to fill a GPU)
_BOUNDS_REDUCERS = 1024  # threads of the second pass, which end in (few, uncontended) atomics


def check_self_intersections(
    mesh: Mesh,
    *,
    reference: Mesh | None = None,
    device=None,
    pair_capacity: int | None = None,
    bvh_constructor: str | None = None,
    bvh_leaf_size: int | None = None,
    pair_search: str | None = None,
    threads: int | None = None,
) -> IntersectionReport:
    """Find the self-intersections of `mesh` (rules in the module docstring).

    Host work is two or three uploads (float64 positions, int32 faces, the reference's
    positions), a few scalars read back, and the pairs and flags only when there are any; the
    bounding-box centre and the float32 BVH copy are made on the device.

    Args:
        mesh: the mesh to check (typically displaced).
        reference: the same mesh before displacement (same `faces`); enables FLIPPED.
        device: Warp device name (None: Warp's default device).
        pair_capacity: initial size of the device pair buffer (default max(1024, F)); on overflow
            the check re-runs once with the exact size needed.
        bvh_constructor: Warp's BVH builder, one of `BVH_CONSTRUCTORS` (None: `DEFAULT_BVH`,
            "lbvh" on CUDA, "sah" on the CPU; "lbvh" on the CPU falls back to "sah", as Warp
            does). The result does not depend on it, only the time.
        bvh_leaf_size: triangles per BVH leaf (None: 1 for the default LBVH on CUDA, else
            Warp's default, 4; "cubql": 0 lets cuBQL choose).
        pair_search: one of `PAIR_SEARCHES` (None: `DEFAULT_PAIR_SEARCH`, "split" on CUDA and
            "fused" on the CPU). The
            result does not depend on it, only the time and the memory (the split search holds
            up to `CANDIDATE_WINDOW` candidate pairs on the device).
        threads: CPU threads of the fused search (None: one per core; ignored on CUDA).

    Raises:
        InputError: not a Mesh, a reference with other faces, a bad capacity, thread count,
            device, BVH constructor, leaf size or pair search, or a BVH that Warp cannot build (e.g.
            "cubql" where this Warp build lacks cuBQL).
    """
    if not isinstance(mesh, Mesh):
        raise InputError(f"check_self_intersections needs a Mesh, got {type(mesh).__name__}")
    if reference is not None:
        if not isinstance(reference, Mesh):
            raise InputError(f"reference must be a Mesh, got {type(reference).__name__}")
        if reference.faces is not mesh.faces and (
            reference.faces.shape != mesh.faces.shape or not np.array_equal(reference.faces, mesh.faces)
        ):
            raise InputError(
                f"reference {reference.name!r} must have the same faces as {mesh.name!r} "
                "(the undisplaced mesh of the same topology)"
            )
    if pair_capacity is not None:
        check_integer(pair_capacity, "pair_capacity", 1)
    if threads is not None:
        check_integer(threads, "threads", 1)
    check_bvh_options(bvh_constructor, bvh_leaf_size)
    if pair_search is not None and pair_search not in PAIR_SEARCHES:
        raise InputError(f"pair_search must be one of {', '.join(PAIR_SEARCHES)}, got {pair_search!r}")

    import warp as wp

    from ..kernels import intersect as kern
    from ..runtime.device import build_mesh, resolve_device
    from ..runtime.launch import cpu_workers
    from ..runtime.transfer import upload_many

    dev = resolve_device(device)
    start = time.perf_counter()
    n_faces = mesh.n_faces
    n_points = mesh.n_vertices

    with wp.ScopedDevice(dev):
        # upload: float64 positions (zero-copy views on the CPU) and int32 faces, converted on
        # the way through pinned staging on CUDA (`_transfer.upload_many`)
        if dev.is_cuda:
            inputs = [(mesh.positions, wp.vec3d), (mesh.faces, wp.vec3i)]
            if reference is not None:
                inputs.append((reference.positions, wp.vec3d))
            uploaded = upload_many(inputs, dev)
            points, faces = uploaded[:2]
            ref_points = uploaded[2] if reference is not None else points
        else:
            points = wp.array(mesh.positions, dtype=wp.vec3d, copy=False)
            faces = wp.array(mesh.faces.astype(np.int32), dtype=wp.vec3i)
            ref_points = points
            if reference is not None:
                ref_points = wp.array(reference.positions, dtype=wp.vec3d, copy=False)
        wp.synchronize_device(dev)
        t_upload = time.perf_counter()

        # prepare (device): bounding-box centre, float32 BVH points, face flags
        n_partial = min(n_points, _BOUNDS_THREADS)
        lowers = wp.empty(n_partial, dtype=wp.vec3d)
        uppers = wp.empty(n_partial, dtype=wp.vec3d)
        wp.launch(kern.partial_bounds, dim=n_partial, inputs=[points], outputs=[lowers, uppers])
        n_reduce = min(n_partial, _BOUNDS_REDUCERS)
        bounds = wp.array(np.array([[np.inf] * 3, [-np.inf] * 3]), dtype=wp.vec3d)
        wp.launch(kern.reduce_bounds, dim=n_reduce, inputs=[lowers, uppers, n_reduce], outputs=[bounds])
        points32 = wp.empty(n_points, dtype=wp.vec3)
        wp.launch(kern.bvh_points, dim=n_points, inputs=[points, bounds], outputs=[points32])
        flags = wp.empty(n_faces, dtype=wp.uint8)
        counters = wp.zeros(3, dtype=wp.int64)  # pairs, candidate pairs, flagged faces
        wp.launch(
            kern.prepare_faces,
            dim=n_faces,
            inputs=[faces, points, ref_points, int(reference is not None)],
            outputs=[flags, counters],
        )
        # the faces seen as the BVH's flat (3F,) index buffer (`faces` owns the memory)
        indices = wp.array(ptr=faces.ptr, dtype=wp.int32, shape=(3 * n_faces,), device=dev)
        wp.synchronize_device(dev)
        t_prepare = time.perf_counter()

        # keep `bvh` referenced until the kernels ran
        default_constructor, default_leaf = DEFAULT_BVH[dev.is_cuda]
        leaf = bvh_leaf_size
        if leaf is None and bvh_constructor in (None, default_constructor):
            leaf = default_leaf
        bvh, constructor = build_mesh(
            points32, indices, constructor=bvh_constructor or default_constructor, leaf_size=leaf
        )
        wp.synchronize_device(dev)
        t_bvh = time.perf_counter()

        search = pair_search or DEFAULT_PAIR_SEARCH["cuda" if dev.is_cuda else "cpu"]
        if search == "split":
            find_pairs = _find_pairs_split
        else:
            workers = cpu_workers(dev, threads)
            find_pairs = functools.partial(_find_pairs_fused, workers=workers)
        capacity = int(pair_capacity) if pair_capacity is not None else max(1024, n_faces)
        reruns = 0
        while True:
            pairs = wp.empty(capacity, dtype=wp.vec2i)
            n_candidates = find_pairs(bvh, points, bounds, faces, flags, pairs, counters)
            totals = counters.numpy()  # pairs, candidates (fused search), flagged faces
            n_pairs = int(totals[0])
            if n_candidates is None:
                n_candidates = int(totals[1])
            if n_pairs <= capacity:
                break
            capacity = n_pairs  # the pair set is deterministic: the exact size suffices
            reruns += 1
            counters[0:2].zero_()
        n_flagged = int(totals[2])
        pair_array = pairs[:n_pairs].numpy() if n_pairs else None
        face_flags = flags.numpy() if n_flagged else None
        if face_flags is not None and dev.is_cpu:
            face_flags = face_flags.copy()  # own the memory, not a view of the Warp buffer
        t_pairs = time.perf_counter()
        del bvh  # freed now (counted in "host"), not whenever the caller's frame ends

    if face_flags is None:
        face_flags = np.zeros(n_faces, dtype=np.uint8)
    if pair_array is None:
        pair_array = np.empty((0, 2), dtype=np.int64)
        partner_counts = np.zeros(n_faces, dtype=np.int64)
        n_intersecting = 0
    else:
        pair_array = pair_array.astype(np.int64).reshape(-1, 2)
        pair_array = pair_array[np.lexsort((pair_array[:, 1], pair_array[:, 0]))]
        partner_counts = np.bincount(pair_array.reshape(-1), minlength=n_faces).astype(np.int64, copy=False)
        face_flags[pair_array.reshape(-1)] |= np.uint8(IntersectionFlag.INTERSECTING)
        n_intersecting = int(np.count_nonzero(partner_counts))
    end = time.perf_counter()
    return IntersectionReport(
        face_flags=face_flags,
        pairs=pair_array,
        n_intersecting_faces=n_intersecting,
        seconds=end - start,
        device=str(dev),
        partner_counts=partner_counts,
        n_candidate_pairs=n_candidates,
        timings={
            "upload": t_upload - start,
            "prepare": t_prepare - t_upload,
            "bvh": t_bvh - t_prepare,
            "pairs": t_pairs - t_bvh,
            "host": end - t_pairs,
            "reruns": reruns,
        },
        bvh_constructor=constructor,
        pair_search=search,
    )


def _find_pairs_fused(bvh, points, bounds, faces, flags, pairs, counters, workers: int = 1) -> None:
    """Run the fused search (`kernels.intersect.find_intersecting_pairs`); it counts its
    candidate pairs in counters[1].

    With several `workers` (CPU threads: Warp runs a CPU launch on one thread and releases the
    GIL), chunks of `CPU_CHUNK_FACES` faces run on a thread pool. Each pool thread appends to
    its own pair buffer and counters — Warp's CPU atomics are plain additions, not safe between
    threads — merged into `pairs` and `counters` afterwards (the host sorts the pairs, so their
    order does not matter; a thread's overflow makes the total exceed the capacity, and the
    caller re-runs as on CUDA)."""
    import warp as wp

    from ..kernels import intersect as kern

    n_faces = len(flags)
    dev = flags.device
    inputs = [bvh.id, points, bounds, faces, flags]
    workers = min(workers, -(-n_faces // CPU_CHUNK_FACES))
    if workers <= 1:
        wp.launch(
            kern.find_intersecting_pairs,
            dim=n_faces,
            inputs=[*inputs, 0],
            outputs=[pairs, counters],
            block_dim=PAIR_BLOCK_DIM,
        )
        return

    local = threading.local()
    buffers: list[tuple[wp.array, wp.array]] = []  # each pool thread's pairs and counters
    lock = threading.Lock()

    def search(first_face: int) -> None:
        mine = getattr(local, "buffers", None)
        if mine is None:
            mine = (wp.empty(len(pairs), dtype=wp.vec2i, device=dev), wp.zeros(2, dtype=wp.int64, device=dev))
            local.buffers = mine
            with lock:
                buffers.append(mine)
        count = min(CPU_CHUNK_FACES, n_faces - first_face)
        wp.launch(
            kern.find_intersecting_pairs,
            dim=count,
            inputs=[*inputs, first_face],
            outputs=list(mine),
            device=dev,
        )

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(search, range(0, n_faces, CPU_CHUNK_FACES)))
    merge_thread_pairs(buffers, pairs, counters)


def merge_thread_pairs(buffers, pairs, counters) -> None:
    """Concatenate the pool threads' (pairs, counters) `buffers` into `pairs` while they fit,
    and write the summed (pairs found, candidates tested) into `counters`."""
    import warp as wp

    n_pairs = n_candidates = 0
    for thread_pairs, thread_counters in buffers:
        found, tested = (int(v) for v in thread_counters.numpy())
        # count=0 means "the whole array" to wp.copy: a thread that found nothing copies nothing
        if 0 < found and n_pairs + found <= len(pairs):
            wp.copy(pairs, thread_pairs, dest_offset=n_pairs, count=found)
        n_pairs += found
        n_candidates += tested
    counters[0:2].assign(np.array([n_pairs, n_candidates], dtype=np.int64))


def _find_pairs_split(bvh, points, bounds, faces, flags, pairs, counters) -> int:
    """Queue the split search (`kernels.intersect.count_candidates`, a scan, then
    `gather_candidates` and `check_candidates` per window of at most `CANDIDATE_WINDOW`
    candidates); returns the number of candidate pairs (one read-back, to size the buffer)."""
    import warp as wp

    from ..kernels import intersect as kern

    n_faces = len(flags)
    traverse = [bvh.id, points, bounds, faces, flags]
    counts = wp.empty(n_faces, dtype=wp.int64)
    wp.launch(kern.count_candidates, dim=n_faces, inputs=traverse, outputs=[counts], block_dim=PAIR_BLOCK_DIM)
    ends = wp.empty(n_faces, dtype=wp.int64)
    wp.utils.array_scan(counts, ends, inclusive=True)
    total = int(ends[n_faces - 1 :].numpy()[0]) if n_faces else 0
    candidates = wp.empty(min(total, CANDIDATE_WINDOW), dtype=wp.vec2i)
    for start in range(0, total, CANDIDATE_WINDOW):
        window = candidates[: min(CANDIDATE_WINDOW, total - start)]
        wp.launch(
            kern.gather_candidates,
            dim=n_faces,
            inputs=[*traverse, counts, ends, wp.int64(start)],
            outputs=[window],
            block_dim=PAIR_BLOCK_DIM,
        )
        wp.launch(
            kern.check_candidates,
            dim=len(window),
            inputs=[window, points, faces],
            outputs=[pairs, counters],
            block_dim=PAIR_BLOCK_DIM,
        )
    return total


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
        largest_safe_scale: min of `critical_strength` (inf when no face ever folds): every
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
    largest_safe_scale: float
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
            "largest_safe_scale": _json_float(self.largest_safe_scale),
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
        largest_safe_scale=largest,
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
