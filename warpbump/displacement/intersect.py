"""Self-intersection detection for (displaced) meshes (fold prediction: `warpbump.displacement.folds`).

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
"""

from __future__ import annotations

import functools
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..geometry.mesh import Mesh
from ..types import BVH_CONSTRUCTORS, InputError, IntersectionFlag, check_bvh_options, check_integer

__all__ = [
    "BVH_CONSTRUCTORS",
    "PAIR_SEARCHES",
    "IntersectionReport",
    "check_self_intersections",
]

DEGENERATE_RELATIVE_AREA = 1.0e-10  # = kernels.intersect.DEGENERATE_RELATIVE_AREA (no Warp import here)

PAIR_SEARCHES = ("fused", "split")

DEFAULT_PAIR_SEARCH = {"cpu": "fused", "cuda": "split"}

CANDIDATE_WINDOW = 1 << 25
CPU_CHUNK_FACES = 16384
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
