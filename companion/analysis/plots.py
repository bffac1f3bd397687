"""Figures in the style of the paper, from a flight log (the vehicle's or a simulation's).

- ``path.png`` (Fig. 2/4): the top-down path over the obstacle map, coloured by the filter's
  intervention norm ||u_safe - u_ref||.
- ``constraints.png`` (Fig. 3): h1, h2 and the minima of nu0, nu1, nu2 over time; the
  velocity tracking error; the filter's deviation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .summary import flying_ticks, intervention_norms


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no screen on a companion computer or a CI machine
    import matplotlib.pyplot as plt

    return plt


def plot_log(log: dict[str, list[dict]], out_dir: str | Path, title: str = "") -> list[Path]:
    """Draw both figures into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ticks = flying_ticks(log.get("/control", []))
    if not ticks:
        raise ValueError("the log has no ticks in flight: nothing to plot")
    return [
        _path_figure(log, ticks, out / "path.png", title),
        _constraint_figure(ticks, out / "constraints.png", title),
    ]


def _path_figure(log: dict, ticks: list[dict], path: Path, title: str) -> Path:
    from matplotlib.collections import LineCollection

    plt = _pyplot()
    p = np.array([m["position_ned_m"] for m in ticks])
    norms = intervention_norms(ticks)
    fig, ax = plt.subplots(figsize=(9, 6))
    altitude = np.median(p[:, 2])
    # The map: what the LiDAR saw (the logged, decimated scans) in a slice around the flight
    # altitude, the ground left out. The filter's obstacle set is drawn apart: it also holds
    # the blind cones' fill, which is not a surface seen.
    for topic, colour, size, label in (
        ("/cloud", "0.45", 4, "LiDAR scans (slice around flight altitude)"),
        ("/obstacles", "tab:orange", 2, "the filter's obstacles (nearest N, with the cone fill)"),
    ):
        chunks = [m["points_ned_m"] for m in log.get(topic, []) if m["points_ned_m"]]
        if not chunks:
            continue
        pts = np.unique(np.round(np.vstack(chunks), 1), axis=0)
        near = (np.abs(pts[:, 2] - altitude) < 1.0) & (pts[:, 2] < -0.3)
        ax.scatter(pts[near, 0], pts[near, 1], s=size, c=colour, label=label, alpha=0.6)
    segments = np.stack((p[:-1, :2], p[1:, :2]), axis=1)
    lines = LineCollection(segments, cmap="viridis", linewidths=2.5)
    lines.set_array(norms[:-1])
    ax.add_collection(lines)
    fig.colorbar(lines, ax=ax, label="||u_safe - u_ref||")
    ax.plot(*p[0, :2], "go", label="start")
    ax.plot(*p[-1, :2], "rs", label="end")
    ax.set_xlabel("north x (m)")
    ax.set_ylabel("east y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{title} path, coloured by the filter's intervention".strip())
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _series(ticks: list[dict], key: str) -> np.ndarray:
    return np.array([np.nan if m.get(key) is None else m[key] for m in ticks], dtype=float)


def _constraint_figure(ticks: list[dict], path: Path, title: str) -> Path:
    plt = _pyplot()
    t = np.array([m["t_s"] for m in ticks])
    t = t - t[0]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax = axes[0]
    for key, label in (
        ("h1", "h1 (composite)"),
        ("nu0_min", "min nu0"),
        ("nu1_min", "min nu1"),
        ("nu2_min", "min nu2"),
        ("h2", "h2 (thrust)"),
    ):
        ax.plot(t, _series(ticks, key), label=label, lw=1.2)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylabel("constraint value")
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    v_err = [
        np.linalg.norm(np.subtract(m["velocity_ned_m_s"], m["command_velocity_ned_m_s"]))
        if m.get("command_velocity_ned_m_s") is not None
        else np.nan
        for m in ticks
    ]
    axes[1].plot(t, v_err, lw=1.0)
    axes[1].set_ylabel("||v - v_cmd|| (m/s)")
    axes[2].plot(t, intervention_norms(ticks), lw=1.0, color="C3")
    axes[2].set_ylabel("||u_safe - u_ref||")
    axes[2].set_xlabel("time in flight (s)")
    axes[0].set_title(f"{title} constraints, tracking and filter deviation".strip())
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
