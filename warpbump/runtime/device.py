"""Warp start-up, device selection and BVH builds, in one place.

Importing this module imports Warp but does not initialise it; `init_warp()` does that once, quietly.
"""

from __future__ import annotations

import functools
import os

import warp as wp

from ..types import InputError, check_bvh_options


@functools.cache
def init_warp() -> None:
    """Initialise Warp once per process with warpbump's settings (no banner, no autodiff)."""
    # The CUDA-driver-missing notice on CPU-only machines is a warning; keep the CLI quiet.
    wp.config.log_level = wp.LOG_ERROR
    if _has_cuda_driver():
        wp.init()
        return
    # Warp's native library prints "Could not find or load the NVIDIA CUDA driver" straight to
    # file descriptor 2 on machines without a GPU; that is the expected case there, so silence
    # just that call.

    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _has_cuda_driver() -> bool:
    import ctypes

    for name in ("libcuda.so", "libcuda.so.1", "nvcuda.dll"):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def resolve_device(device: str | None = None) -> wp.Device:
    """Return the Warp device for a user-supplied name ("cpu", "cuda", "cuda:0"; None = Warp's
    default, which is the first GPU when there is one).

    Raises:
        InputError: the device does not exist on this machine.
    """
    init_warp()
    if device is None:
        return wp.get_device()
    if str(device).startswith("cuda") and not wp.is_cuda_available():
        # asked before Warp looks: its CUDA probe prints raw driver errors on a CPU-only machine
        raise InputError(f"unknown device {device!r}: this machine has no CUDA device (only cpu)")
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError) as exc:
        names = ", ".join(str(d) for d in wp.get_devices())
        raise InputError(f"unknown device {device!r}; this machine has: {names}") from exc


def device_names() -> list[str]:
    """Aliases of every Warp device on this machine ("cpu" first)."""
    init_warp()
    return [d.alias for d in wp.get_devices()]


def build_mesh(
    points: wp.array, indices: wp.array, *, constructor: str | None = None, leaf_size: int | None = None
) -> tuple[wp.Mesh, str]:
    """A `wp.Mesh` on the points' device with the named BVH builder (see `types.BVH_CONSTRUCTORS`;
    None: SAH on the CPU, LBVH on CUDA; "lbvh" on the CPU is SAH, Warp's own fallback, without its
    warning) and leaf size (None: Warp's default). Returns the mesh and the builder used.

    Raises:
        InputError: bad options, or a BVH this Warp build cannot make (e.g. "cubql" without cuBQL).
    """
    check_bvh_options(constructor, leaf_size)
    dev = points.device
    used = constructor or ("sah" if dev.is_cpu else "lbvh")
    if dev.is_cpu and used == "lbvh":
        used = "sah"
    try:
        mesh = wp.Mesh(points=points, indices=indices, bvh_constructor=used, bvh_leaf_size=leaf_size)
    except (RuntimeError, ValueError) as exc:
        hint = " (this Warp build may lack cuBQL; use 'sah' or 'lbvh')" if used == "cubql" else ""
        raise InputError(f"Warp could not build a {used!r} BVH on {dev}: {exc}{hint}") from exc
    return mesh, used


def available_host_memory() -> int | None:
    """This machine's available memory in bytes (Linux's MemAvailable, else the free physical
    pages), or None where neither can be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return None
