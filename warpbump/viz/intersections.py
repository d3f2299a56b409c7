"""Pictures of self-intersection diagnostics with pyvista (imported here only, never by the core).

`show_diagnostics` draws the (displaced) mesh with every face coloured by its category —
clean, intersecting, flipped, degenerate — the intersecting pairs' faces outlined, the
predicted folds as a translucent overlay, and a legend. With `screenshot` it renders offscreen
(headless: EGL, which needs no display server); with `show` it opens an interactive window.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from ..geometry.mesh import Mesh
from ..types import InputError

CATEGORIES = [  # (name, colour), in legend order; index = category id
    ("clean", "#b9bec7"),
    ("intersecting", "#d7263d"),
    ("flipped, not intersecting", "#f49d37"),  # a face both is drawn (and counted) as intersecting
    ("degenerate", "#a23b72"),
]
FOLD_COLOUR = "#2e86ab"


def face_categories(flags: np.ndarray) -> np.ndarray:
    """(F,) int category per face from `IntersectionFlag` bits; intersecting wins over flipped
    over degenerate."""
    from ..types import IntersectionFlag

    flags = np.asarray(flags).astype(np.int64)
    cat = np.zeros(len(flags), dtype=np.int64)
    cat[(flags & int(IntersectionFlag.DEGENERATE)) != 0] = 3
    cat[(flags & int(IntersectionFlag.FLIPPED)) != 0] = 2
    cat[(flags & int(IntersectionFlag.INTERSECTING)) != 0] = 1
    return cat


def legend_entries(categories: np.ndarray, predicted: np.ndarray | None = None) -> list[list[str]]:
    """[label, colour] per legend row: each colour's faces, counted as drawn (`face_categories`),
    then the predicted folds (an overlay, counted on their own) when there are any."""
    rows = [
        [f"{name} ({int(np.count_nonzero(categories == k))})", colour]
        for k, (name, colour) in enumerate(CATEGORIES)
    ]
    if predicted is not None and np.any(predicted):
        rows.append([f"predicted fold ({int(np.count_nonzero(predicted))})", FOLD_COLOUR])
    return rows


def can_show_windows() -> bool:
    """Whether an interactive window can open: on Linux and the BSDs only with an X11 or
    Wayland display (macOS and Windows always have one)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _pyvista():
    # Headless machines (CI) have no X server: ask VTK for an EGL window before it loads.
    if not os.environ.get("DISPLAY") and "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ:
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    try:
        import pyvista as pv
    except ImportError as exc:
        raise InputError(
            f"pictures need pyvista, a dependency of warpbump that did not import ({exc}): "
            "reinstall warpbump (pip install warpbump) in this environment"
        ) from exc
    return pv


def to_polydata(mesh: Mesh):
    """The mesh as pyvista PolyData (shared positions, triangle cells)."""
    pv = _pyvista()
    cells = np.hstack([np.full((mesh.n_faces, 1), 3), mesh.faces]).astype(np.int64).ravel()
    return pv.PolyData(mesh.positions.astype(np.float64), cells)


def show_diagnostics(
    mesh: Mesh,
    flags: np.ndarray,
    *,
    pairs: np.ndarray | None = None,
    predicted: np.ndarray | None = None,
    screenshot: str | os.PathLike | None = None,
    show: bool = False,
    window_size: tuple[int, int] = (1024, 768),
    title: str | None = None,
    camera: tuple | None = None,
) -> Path | None:
    """Draw `mesh` with per-face `flags` (IntersectionFlag bits, (F,)).

    Args:
        pairs: (K, 2) intersecting face pairs; their faces are outlined in black.
        predicted: (F,) bool faces predicted to fold (drawn as a translucent blue overlay).
        screenshot: write a PNG here (offscreen rendering).
        show: open an interactive window (needs a display).
        camera: (position, target) of the view, Z up; default an isometric view of the mesh.

    Returns:
        The screenshot path, if one was written.
    """
    pv = _pyvista()
    if screenshot is None and not show:
        raise InputError("nothing to do: give a screenshot path or show=True")
    poly = to_polydata(mesh)
    cat = face_categories(flags)
    poly.cell_data["category"] = cat
    plotter = pv.Plotter(off_screen=not show, window_size=window_size)
    plotter.set_background("white")
    edges = mesh.n_faces <= 20000
    clean = np.flatnonzero(cat == 0)
    flagged = np.flatnonzero(cat != 0)
    # Problems often sit inside the surface (folds through the interior): draw the clean faces
    # translucent when anything is flagged, the flagged ones opaque in their category colour.
    if len(clean):
        plotter.add_mesh(
            poly.extract_cells(clean),
            color=CATEGORIES[0][1],
            opacity=0.3 if len(flagged) else 1.0,
            show_edges=edges,
            edge_color="#6b7078",
            line_width=0.3,
        )
    for k, (_, colour) in enumerate(CATEGORIES[1:], start=1):
        faces = np.flatnonzero(cat == k)
        if len(faces):
            plotter.add_mesh(
                poly.extract_cells(faces),
                color=colour,
                show_edges=edges,
                edge_color="#30343b",
                line_width=0.3,
            )
    if pairs is not None and len(pairs):
        hot = np.unique(np.asarray(pairs).reshape(-1))
        plotter.add_mesh(
            poly.extract_cells(hot).extract_feature_edges(
                boundary_edges=True, feature_edges=False, manifold_edges=False, non_manifold_edges=False
            ),
            color="black",
            line_width=2.0,
        )
    legend = legend_entries(cat, predicted)
    if predicted is not None and np.any(predicted):
        plotter.add_mesh(poly.extract_cells(np.flatnonzero(predicted)), color=FOLD_COLOUR, opacity=0.45)
    plotter.add_legend(legend, bcolor="white", face="rectangle", loc="upper left", size=(0.44, 0.2))
    if title:
        plotter.add_text(title, position="lower_left", font_size=10, color="black")
    if camera is not None:
        plotter.camera_position = [tuple(camera[0]), tuple(camera[1]), (0.0, 0.0, 1.0)]
    else:
        plotter.camera_position = "iso"
        plotter.reset_camera()
    written = None
    if screenshot is not None:
        from ..io.images import write_image

        # through warpbump's own PNG writer: atomic, any case of the suffix, clear errors
        written = write_image(Path(screenshot), np.asarray(plotter.screenshot(None, return_img=True)))
    if show:
        plotter.show()
    plotter.close()
    return written
