"""Figures of ``tetracmm dynamics``: settle time against move length, reversal error per point,
the natural frequencies (and their map over the 30 points), the dynamic error against the scan
speed and the envelope."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import new_figure, save

__all__ = ["settle_figure", "reversal_figure", "modes_figure", "speed_figure", "envelope_figure"]


def settle_figure(result: dict, path) -> Path:
    """Settle time (ms) against move length (mm), one line per threshold."""
    fig, ax = new_figure(figsize=(6.4, 4.2))
    moves = np.array([r["move_m"] for r in result["moves"]]) * 1e3
    for t in result["thresholds_m"]:
        times = np.array([r["settle_time_s"][f"{t:g}"] for r in result["moves"]]) * 1e3
        ax.plot(moves, times, "o-", label=f"within {t * 1e6:g} um")
    ax.set_xscale("log")
    ax.set_xlabel("move length (mm)")
    ax.set_ylabel("settle time after the move (ms)")
    ax.set_title(f"sin^2 ramps at {result['moves'][0]['peak_acceleration_m_s2']:g} m/s^2")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save(fig, path)


def reversal_figure(result: dict, path) -> Path:
    """The reversal error at each point and axis: the twin at the stop, after the dwell, and the
    closed form."""
    fig, ax = new_figure(figsize=(9, 4.2))
    stop = np.array(result["reversal_error_m"]) * 1e6
    rest = np.array(result["reversal_after_dwell_m"]) * 1e6
    cf = np.array(result["closed_form_m"], float) * 1e6  # None (no closed form): NaN
    n = np.arange(1, len(stop) + 1)
    for a, (name, colour) in enumerate(zip(result["axes"], ("C0", "C1", "C2"))):
        ax.plot(n, stop[:, a], "o", color=colour, label=f"{name}: twin at the stop")
        ax.plot(n, rest[:, a], ".", color=colour, alpha=0.5, label=f"{name}: after {result['dwell_s']:g} s")
        ax.plot(n, cf[:, a], "_", color=colour, markersize=12, label=f"{name}: closed form")
    ax.set_xlabel("measuring point")
    ax.set_ylabel("reversal error (um)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    return save(fig, path)


def modes_figure(result: dict, path) -> Path:
    """The natural frequencies at the pose (the servo-held twin's and the elastic frame's) and,
    with the map, the first frequency of both at each measuring point and the twin's over the xy
    plane at the home height (a heat map, the measuring points marked)."""
    has_map = "map" in result
    fig, axes = new_figure(ncols=3 if has_map else 1, figsize=(15, 4.2) if has_map else (6.4, 4.2))
    ax = axes[0] if has_map else axes
    twin = np.array(result["frequencies_hz"])
    frame = np.array(result["frame"]["frequencies_hz"])
    ax.bar(np.arange(1, len(twin) + 1) - 0.2, twin, width=0.4, label=f"twin (servo-held {result.get('frame_setting', 'rigid')} frame)")
    ax.bar(np.arange(1, len(frame) + 1) + 0.2, frame, width=0.4, label="elastic frame (closed form, motors held)")
    ax.set_xlabel("mode")
    ax.set_ylabel("natural frequency (Hz)")
    ax.set_yscale("log")
    ax.set_title(f"tip at {np.round(np.array(result['tip_m']) * 1e3, 1).tolist()} mm")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if has_map:
        ax = axes[1]
        n = np.arange(1, len(result["map"]["twin_first_hz"]) + 1)
        ax.plot(n, result["map"]["twin_first_hz"], "o-", label="twin")
        ax.plot(n, result["map"]["frame_first_hz"], "s-", label="elastic frame")
        ax.set_xlabel("measuring point")
        ax.set_ylabel("first natural frequency (Hz)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        grid = result["map"]["grid"]
        xs, ys = np.array(grid["x_m"]) * 1e3, np.array(grid["y_m"]) * 1e3
        f = np.array([np.nan if v is None else v for v in grid["twin_first_hz"]], float).reshape(len(xs), len(ys))
        h = xs[1] - xs[0] if len(xs) > 1 else 1.0
        ax = axes[2]
        im = ax.imshow(f.T, origin="lower", extent=[xs[0] - h / 2, xs[-1] + h / 2, ys[0] - h / 2, ys[-1] + h / 2],
                       cmap="viridis")
        pts = np.array(result["map"]["tips_m"]) * 1e3
        ax.scatter(pts[:, 0], pts[:, 1], s=10, c="white", edgecolors="black", linewidths=0.5,
                   label="measuring points (other heights)")
        fig.colorbar(im, ax=ax, label="twin's first natural frequency (Hz)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_title(f"over the xy plane at z = {grid['z_m'] * 1e3:.1f} mm")
        ax.legend(fontsize=7, loc="upper right")
    return save(fig, path)


def speed_figure(result: dict, path) -> Path:
    """The dynamic error (max and rms) and the frame's deflection against the scan speed, one
    colour per trajectory (log-log)."""
    fig, ax = new_figure(figsize=(6.4, 4.2))
    v = np.array(result["speeds_m_s"]) * 1e3
    for k, (name, r) in enumerate(result["trajectories"].items()):
        c = f"C{k}"
        ax.plot(v, np.maximum(r["max_dynamic_error_m"], 1e-15), "o-", color=c, label=f"{name}: max")
        ax.plot(v, np.maximum(r["rms_dynamic_error_m"], 1e-15), "s--", color=c, alpha=0.6, label=f"{name}: rms")
        ax.plot(v, r["max_deflection_m"], ":", color=c, alpha=0.6, label=f"{name}: frame deflection")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("scan speed (mm/s)")
    ax.set_ylabel("m")
    ax.set_title(f"dynamic error, {result['mode']} mode, {result['frame']} frame")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return save(fig, path)


def envelope_figure(result: dict, path) -> Path:
    """The envelope: the scans' cruise dynamic error against the speed and the moves' against the
    acceleration (log-log), each table's limit (its fraction of the AM sigma) as a line."""
    fig, (a1, a2) = new_figure(ncols=2, figsize=(10, 4.2))
    a1.plot(np.array(result["speeds_m_s"]) * 1e3, np.maximum(result["scan_cruise_max_dynamic_error_m"], 1e-15), "o-")
    a2.plot(result["accelerations_m_s2"], np.maximum(result["move_max_dynamic_error_m"], 1e-15), "o-")
    for k, (table, r) in enumerate(result["tables"].items()):
        for ax in (a1, a2):
            ax.axhline(r["threshold_m"], color=f"C{k + 1}", ls="--",
                       label=f"{table}: {result['fraction']:g} x AM sigma ({r['threshold_m'] * 1e9:.3g} nm)")
    a1.set_xlabel("scan speed (mm/s)")
    a2.set_xlabel("peak acceleration of the move (m/s^2)")
    for ax in (a1, a2):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel("largest dynamic error (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    a1.set_title(f"scanning (cruise), {result['mode']} mode")
    a2.set_title("moving (0.2 s sin^2 ramps)")
    return save(fig, path)
