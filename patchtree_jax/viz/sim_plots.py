"""Pictures of the simulated tests: resisted-force polytopes (Fig. 5(c)) and shake traces (Fig. 6).

Matplotlib with the Agg backend (headless). Inputs are plain arrays.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
from scipy.spatial import ConvexHull, QhullError  # noqa: E402

from patchtree_jax._io import atomic_output  # noqa: E402


def force_vectors(directions: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """``[n, 3]`` N: the largest held force along each unit direction ``[n, 3]``."""
    return np.asarray(directions, dtype=np.float64) * np.asarray(forces, dtype=np.float64)[:, None]


def draw_polytope(ax, vectors: np.ndarray, *, color: str = "tab:orange", title: str = "") -> None:
    """Draw the convex hull of force vectors ``[n, 3]`` (N) on a 3-D axis, with the vectors as points."""
    vectors = np.asarray(vectors, dtype=np.float64)
    pts = np.vstack([vectors, np.zeros((1, 3))])
    try:
        hull = ConvexHull(pts)
        faces = [pts[s] for s in hull.simplices]
        ax.add_collection3d(
            Poly3DCollection(faces, facecolor=color, edgecolor="k", linewidths=0.3, alpha=0.35)
        )
    except QhullError:
        pass  # flat or degenerate set: points only
    ax.scatter(vectors[:, 0], vectors[:, 1], vectors[:, 2], color="k", s=6)
    r = max(float(np.abs(pts).max()), 1e-3)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_zlim(-r, r)
    ax.set_xlabel("Fx (N)")
    ax.set_ylabel("Fy (N)")
    ax.set_zlabel("Fz (N)")
    ax.set_box_aspect(None, zoom=0.85)  # room for the z label
    ax.set_title(title, fontsize=9)


def plot_polytopes(panels: list[tuple[str, np.ndarray]], path: str | os.PathLike[str]) -> None:
    """One 3-D panel per ``(title, vectors [n, 3])``: the polytope of maximum resisted forces."""
    fig = plt.figure(figsize=(4.2 * len(panels), 4.2))
    for i, (title, vectors) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        draw_polytope(ax, vectors, color=f"C{i + 1}", title=title)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def draw_shake_trace(
    ax,
    time: np.ndarray,
    accel: np.ndarray,
    displacement_mm: np.ndarray,
    *,
    slip_time: float | None,
    title: str = "",
    displacement_cap_mm: float = 30.0,
) -> None:
    """Mount acceleration (m/s², left axis) and object displacement (mm, right axis) versus time.

    The displacement axis stops at ``displacement_cap_mm`` (a dropped object falls metres, which
    would flatten the millimetre slips before the drop); the label says when it is cut.
    """
    ax.plot(time, accel, color="tab:blue", lw=0.8, label="mount acceleration")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("acceleration (m/s²)", color="tab:blue")
    twin = ax.twinx()
    twin.plot(time, displacement_mm, color="tab:red", lw=1.0, label="object slip")
    label = "object displacement (mm)"
    if np.nanmax(displacement_mm, initial=0.0) > displacement_cap_mm:
        twin.set_ylim(0.0, displacement_cap_mm)
        label += f", cut at {displacement_cap_mm:g}"
    twin.set_ylabel(label, color="tab:red")
    if slip_time is not None and np.isfinite(slip_time):
        ax.axvline(slip_time, color="k", ls="--", lw=0.8)
    ax.set_title(title, fontsize=9)


def plot_shake_report(
    polytopes: list[tuple[str, np.ndarray]],
    traces: list[list[tuple[str, np.ndarray, np.ndarray, np.ndarray, float | None]]],
    path: str | os.PathLike[str],
) -> None:
    """One row per grasp: its polytope, then an acceleration-vs-time trace per shake axis.

    Args:
        polytopes: ``(title, vectors [n, 3])`` per grasp.
        traces: per grasp, per axis ``(title, time [T], accel [T], displacement_mm [T], slip_time)``.
    """
    rows = len(polytopes)
    cols = 1 + max((len(t) for t in traces), default=0)
    fig = plt.figure(figsize=(4.4 * cols, 3.8 * rows))
    for r, ((title, vectors), axes) in enumerate(zip(polytopes, traces, strict=True)):
        ax = fig.add_subplot(rows, cols, r * cols + 1, projection="3d")
        draw_polytope(ax, vectors, color=f"C{r + 1}", title=title)
        for c, (t_title, t, a, d, slip) in enumerate(axes):
            draw_shake_trace(
                fig.add_subplot(rows, cols, r * cols + 2 + c), t, a, d, slip_time=slip, title=t_title
            )
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
