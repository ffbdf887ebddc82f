"""The shot picture: retargeted curves with their ±2σ band, the label times, and a strip of per-frame confidence.

One row per parameter (each in its own units) over the stage time codes, then a strip of the normalised
``retarget:variance`` (scaled from its smallest to its largest value over the shot; dark: less certain) with the
"check these" frames marked. The figure is ``CURVES_WIDTH`` x (``ROW_HEIGHT`` per parameter + ``STRIP_HEIGHT``) pixels.
"""

from __future__ import annotations

import os

import numpy as np

from usdretarget.plot import require_matplotlib
from usdretarget.usd.retargeted_shot import RetargetedShot

__all__ = ["DPI", "CURVES_WIDTH", "ROW_HEIGHT", "STRIP_HEIGHT", "curves_size", "draw_curves", "save_curves"]

DPI = 100
CURVES_WIDTH = 1200
ROW_HEIGHT = 180
STRIP_HEIGHT = 220


def curves_size(n_params: int) -> tuple[int, int]:
    """(width, height) in pixels of the shot picture with ``n_params`` curve rows."""
    return CURVES_WIDTH, ROW_HEIGHT * n_params + STRIP_HEIGHT


def frame_axis(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x (T,), gaps (G,) indices k where a gap precedes frame k): x is the time code when the frames are evenly
    spaced, else the frame index (a shot made of separate segments then fills the width; the ticks still read as
    time codes)."""
    t = np.asarray(times, dtype=np.float64)
    if t.size < 3:
        return t, np.zeros(0, dtype=np.int64)
    step = np.diff(t)
    gaps = np.flatnonzero(step > 1.5 * np.median(step)) + 1
    return (t, gaps) if gaps.size == 0 else (np.arange(t.size, dtype=np.float64), gaps)


def _broken(x: np.ndarray, y: np.ndarray, gaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y with NaN inserted before each gap so a line does not bridge it."""
    if gaps.size == 0:
        return x, y
    return np.insert(x, gaps, np.nan), np.insert(y, gaps, np.nan)


def _shorten(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[: text.rfind(",", 0, limit)] + ", ..."


def draw_curves(shot: RetargetedShot, columns: list[int]):
    """A matplotlib Figure of the parameters ``columns`` of ``shot`` (see the module docstring)."""
    from usdretarget.usd.check_frames import compact_ranges, top_variance_frames

    plt = require_matplotlib()
    width, height = curves_size(len(columns))
    fig = plt.figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    ratios = [ROW_HEIGHT] * len(columns) + [STRIP_HEIGHT * 0.45]
    grid = fig.add_gridspec(len(columns) + 1, 1, height_ratios=ratios, hspace=0.12,
                            left=0.13, right=0.98, top=1 - 30 / height, bottom=110 / height)
    t = shot.times
    x, gaps = frame_axis(t)
    segmented = gaps.size > 0
    labels = shot.label_times[(shot.label_times >= t[0]) & (shot.label_times <= t[-1])] if t.size else shot.label_times
    label_x = np.interp(labels, t, x) if segmented else labels
    axes = []
    for row, j in enumerate(columns):
        ax = fig.add_subplot(grid[row], sharex=axes[0] if axes else None)
        axes.append(ax)
        y = shot.values[:, j]
        if shot.stddev is not None and np.isfinite(shot.stddev[:, j]).any():
            s = np.nan_to_num(shot.stddev[:, j])
            bx, low = _broken(x, y - 2 * s, gaps)
            _, high = _broken(x, y + 2 * s, gaps)
            ax.fill_between(bx, low, high, color="tab:blue", alpha=0.22, linewidth=0,
                            label="±2σ" if row == 0 else None)
        ax.plot(*_broken(x, y, gaps), color="tab:blue", linewidth=1.2)
        for k, lx in enumerate(label_x):
            ax.axvline(lx, color="tab:orange", linewidth=0.8, alpha=0.8,
                       label=f"labels ({label_x.size})" if row == 0 and k == 0 else None)
        for g in gaps:
            ax.axvline(x[g] - 0.5, color="0.3", linewidth=0.8, linestyle=":")
        ax.set_ylabel(shot.names[j], rotation=0, ha="right", va="center", fontsize=8)
        ax.tick_params(labelbottom=False, labelsize=8)
        ax.grid(True, alpha=0.25)
    if axes:
        axes[0].legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.8)
        axes[0].set_title(f"{shot.shot.name}: {shot.anim_path}", fontsize=10, loc="left")
    strip = fig.add_subplot(grid[len(columns)], sharex=axes[0] if axes else None)
    if shot.variance is not None and shot.variance.size:
        var = np.asarray(shot.variance, dtype=np.float64)
        finite = var[np.isfinite(var)]
        low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        norm = np.clip((np.nan_to_num(var, nan=high) - low) / (high - low if high > low else 1.0), 0.0, 1.0)
        step = float(np.median(np.diff(x))) if x.size > 1 else 1.0
        strip.imshow(norm[None, :], aspect="auto", cmap="Greys", vmin=0.0, vmax=1.0, interpolation="nearest",
                     extent=(x[0] - step / 2, x[-1] + step / 2, 0, 1))
        strip.plot(*_broken(x, 0.05 + 0.9 * norm, gaps), color="tab:blue", linewidth=0.8)
        check = top_variance_frames(t, var)
        check_x = np.interp(check, t, x) if segmented else check
        strip.plot(check_x, np.full(check.size, 1.0), "v", color="tab:red", markersize=5, clip_on=False)
        strip.set_ylim(0.0, 1.0)
        axis = "frame (separate segments; ticks are time codes)" if segmented else "time code"
        strip.set_xlabel(f"{axis}\nstrip: retarget:variance from {low:.3g} (white) to {high:.3g} (black), darker = "
                         f"less certain;  red: check these {_shorten(compact_ranges(check, t))}", fontsize=8)
    strip.set_yticks([])
    strip.set_ylabel("variance", rotation=0, ha="right", va="center", fontsize=9)
    strip.tick_params(labelsize=8)
    if t.size > 1:
        strip.set_xlim(x[0], x[-1])
    if segmented:
        from matplotlib.ticker import FuncFormatter, MaxNLocator

        strip.xaxis.set_major_locator(MaxNLocator(12, integer=True))
        strip.xaxis.set_major_formatter(FuncFormatter(
            lambda v, _pos: f"{t[int(round(v))]:g}" if 0 <= round(v) < t.size else ""))
    return fig


def save_curves(shot: RetargetedShot, columns: list[int], path: str | os.PathLike) -> str:
    """Draw and write the shot picture to ``path`` (PNG); returns the path."""
    plt = require_matplotlib()
    fig = draw_curves(shot, columns)
    try:
        fig.savefig(os.fspath(path), dpi=DPI)
    finally:
        plt.close(fig)
    return os.fspath(path)
