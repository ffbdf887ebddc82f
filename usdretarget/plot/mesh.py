"""The frame picture: the character's deformed mesh at one frame beside the capture at that frame.

Left: the mesh seen from the front (the stage's up axis up; Y-up looks down -Z, Z-up looks down +Y), its
triangles coloured by their distance from the rest pose, flat-shaded and drawn back to front (vectorised: a
5k-point head draws in about a second), with the controls that are not blend shapes (e.g. ``jawRotate``) and the
strongest blend-shape weights written as values. Without a blend-shape mesh the parameter values are drawn as
bars. Right: the markers from the front (the occluded ones named), or the source curves as bars. The figure is
``FRAME_WIDTH`` x ``FRAME_HEIGHT`` pixels.
"""

from __future__ import annotations

import os

import numpy as np

from usdretarget.plot import require_matplotlib
from usdretarget.plot.curves import DPI
from usdretarget.usd.retargeted_shot import Capture, FramePose

__all__ = ["FRAME_WIDTH", "FRAME_HEIGHT", "front_view", "shaded_triangles", "draw_frame", "save_frame"]

FRAME_WIDTH = 1400
FRAME_HEIGHT = 700


def front_view(points: np.ndarray, up_axis: str = "Y") -> tuple[np.ndarray, np.ndarray]:
    """(xy (N, 2) screen coordinates, depth (N,) larger = nearer the viewer) of world points (N, 3)."""
    p = np.asarray(points, dtype=np.float64)
    if str(up_axis).upper() == "Z":
        return p[:, [0, 2]], -p[:, 1]
    return p[:, [0, 1]], p[:, 2]


def shaded_triangles(points: np.ndarray, triangles: np.ndarray, up_axis: str = "Y", *, with_order: bool = False):
    """(polygons (F, 3, 2) screen triangles back to front, shade (F,) in [0, 1]) for a flat-shaded front view
    (+ the triangle order (F,) with ``with_order``)."""
    xy, depth = front_view(points, up_axis)
    p = np.asarray(points, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    normal = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    length = np.linalg.norm(normal, axis=1)
    normal = normal / np.where(length > 0, length, 1.0)[:, None]
    view = np.array([0.0, -1.0, 0.0]) if str(up_axis).upper() == "Z" else np.array([0.0, 0.0, 1.0])
    shade = 0.25 + 0.75 * np.abs(normal @ view)  # two-sided: winding varies between meshes
    order = np.argsort(depth[tri].mean(axis=1), kind="stable")
    return (xy[tri[order]], shade[order], order) if with_order else (xy[tri[order]], shade[order])


def _draw_mesh(ax, fig, pose: FramePose) -> None:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize

    polys, shade, order = shaded_triangles(pose.points, pose.triangles, pose.up_axis, with_order=True)
    moved = np.zeros(len(pose.points))
    if pose.neutral is not None:
        moved = np.linalg.norm(pose.points - pose.neutral, axis=1)
    tri_moved = moved[np.asarray(pose.triangles)[order]].mean(axis=1)
    top = float(tri_moved.max()) if tri_moved.size and tri_moved.max() > 0 else 1.0
    norm = Normalize(0.0, top)
    cmap = colormaps["magma"]
    colors = cmap(0.15 + 0.8 * norm(tri_moved))[:, :3] * shade[:, None]
    small = len(polys) < 5000
    ax.add_collection(PolyCollection(polys, facecolors=np.clip(colors, 0, 1),
                                     edgecolors=(0, 0, 0, 0.25) if small else "none",
                                     linewidths=0.3 if small else 0.0, antialiaseds=small))
    xy = polys.reshape(-1, 2)
    ax.set_xlim(xy[:, 0].min(), xy[:, 0].max())
    ax.set_ylim(xy[:, 1].min(), xy[:, 1].max())
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{pose.mesh_path} at {pose.time:g} ({len(pose.points)} points)", fontsize=10)
    bar = fig.colorbar(ScalarMappable(norm, cmap), ax=ax, fraction=0.04, pad=0.02)
    bar.set_label("distance from the rest pose (stage units)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    strongest = sorted(pose.weights.items(), key=lambda kv: -abs(kv[1]))[:6]
    lines = [f"{n} = {v:.4g}" for n, v in pose.controls.items()]
    lines += [f"{n} = {v:.3f}" for n, v in strongest if abs(v) >= 0.05]
    if lines:
        text = "\n".join(lines)
        ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize=9, va="bottom", family="monospace",
                bbox=dict(facecolor="white", alpha=0.8, edgecolor="0.7"))


def _bars(ax, names, values, valid=None, title="") -> None:
    y = np.arange(len(names))
    colors = ["tab:blue" if valid is None or valid[k] else "0.8" for k in range(len(names))]
    ax.barh(y, values, color=colors)
    ax.set_yticks(y, labels=list(names), fontsize=max(4, min(9, int(500 / max(1, len(names))))))
    ax.invert_yaxis()
    ax.grid(True, axis="x", alpha=0.3)
    ax.set_title(title, fontsize=10)


def _draw_markers(ax, capture: Capture, up_axis: str) -> None:
    xy, _ = front_view(capture.points, up_axis)
    ok = np.asarray(capture.valid, dtype=bool)
    ax.scatter(xy[ok, 0], xy[ok, 1], s=18, color="tab:blue", label=f"markers seen ({int(ok.sum())})")
    for k in np.flatnonzero(ok):
        ax.annotate(capture.names[k], xy[k], fontsize=5, color="0.4", xytext=(2, 2), textcoords="offset points")
    hidden = [capture.names[k] for k in np.flatnonzero(~ok)]
    if hidden:
        ax.text(0.02, 0.02, "occluded: " + ", ".join(hidden), transform=ax.transAxes, fontsize=8, color="tab:red",
                va="bottom", wrap=True)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("m (world, front view)", fontsize=8)
    ax.tick_params(labelsize=8)


def draw_frame(pose: FramePose, capture: Capture | None):
    """A matplotlib Figure: the deformed character (or its values) beside the capture at the same frame."""
    plt = require_matplotlib()
    fig = plt.figure(figsize=(FRAME_WIDTH / DPI, FRAME_HEIGHT / DPI), dpi=DPI)
    left, right = fig.subplots(1, 2, gridspec_kw=dict(left=0.08, right=0.98, top=0.92, bottom=0.08, wspace=0.25))
    if pose.points is not None:
        _draw_mesh(left, fig, pose)
    else:
        values = {**pose.weights, **pose.controls}
        _bars(left, list(values), list(values.values()), title=f"character parameters at {pose.time:g} "
                                                                 "(no blend-shape mesh bound)")
    if capture is None:
        right.text(0.5, 0.5, "the graph names no capture reader", ha="center", va="center")
        right.set_axis_off()
    elif capture.kind == "markers":
        _draw_markers(right, capture, pose.up_axis)
        right.set_title(f"capture {capture.prim_path} at {pose.time:g}", fontsize=10)
    else:
        _bars(right, capture.names, capture.values, capture.valid,
              title=f"source curves {capture.prim_path} at {pose.time:g}"
                    + ("" if np.asarray(capture.valid).any() else " (no data: tracking lost)"))
    return fig


def save_frame(pose: FramePose, capture: Capture | None, path: str | os.PathLike) -> str:
    """Draw and write the frame picture to ``path`` (PNG); returns the path."""
    plt = require_matplotlib()
    fig = draw_frame(pose, capture)
    try:
        fig.savefig(os.fspath(path), dpi=DPI)
    finally:
        plt.close(fig)
    return os.fspath(path)
