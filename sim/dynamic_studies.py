"""The dynamic twin's speed and envelope studies (``tetracmm dynamics speed|envelope``): scans at
several speeds, moves at several accelerations and the wait after a move, each judged by its
dynamic error (:func:`sim.dynamics.dynamic_error`: the moving machine's estimate minus the
quasi-static machine's at the motor positions its encoders read), and the largest speed or
acceleration below a limit."""

from __future__ import annotations

import math

import numpy as np

import kinematics as kin

from .dynamics import dynamic_error, run_trajectory
from .machine import VirtualMachine
from .trajectories import move as move_trajectory, scan as scan_trajectory

__all__ = ["scan_errors", "largest_below", "move_errors", "wait_after_move", "HOLD_S", "MOVE_RAMP_S"]

#: s at rest before a scan's ramp (scan_trajectory's hold)
HOLD_S = 0.05
#: s, the sin^2 ramps of the envelope's moves
MOVE_RAMP_S = 0.2


def scan_errors(vm: VirtualMachine, trajectories, speeds_m_s, *, duration: float, accel: float, radius: float,
                mode: str = "encoder", progress=None):
    """Each scan of ``trajectories`` (``sim.SCANS`` names) at each speed (m/s; ``duration`` s at
    speed, sin^2 ramps at peak ``accel`` m/s^2, the arc's ``radius`` m): per trajectory the
    runs' dynamic-error summaries, the cruise's largest dynamic error, the ramp, length and
    peak acceleration (lists over the speeds); and the runs, keyed (trajectory, speed).
    ``progress(done, total)`` after each run."""
    g = vm.geometry
    dt = vm.model.opt.timestep
    out, runs = {}, {}
    total, done = len(trajectories) * len(speeds_m_s), 0
    for kind in trajectories:
        rows = {k: [] for k in ("max_dynamic_error_m", "rms_dynamic_error_m", "max_tip_error_m", "rms_tip_error_m",
                                "max_deflection_m", "cruise_max_dynamic_error_m", "ramp_s", "length_m",
                                "peak_acceleration_m_s2")}
        for v in speeds_m_s:
            tr = scan_trajectory(g, kind, v, dt, duration=duration, accel=accel, radius=radius, settle=HOLD_S)
            kin.inverse(g, tr.tips[[0, len(tr.tips) // 2, -1]])  # outside the workspace: OutOfWorkspace
            run = run_trajectory(vm, tr, noise=False)
            e = dynamic_error(vm, run, mode=mode)
            summary = e.summary()
            start = round(HOLD_S / dt) + round(tr.ramp / dt)  # the hold, then the ramp: the cruise follows
            cruise = (e.index >= start) & (e.index <= start + round(duration / dt))
            for key, value in summary.items():
                rows[key].append(value)
            rows["cruise_max_dynamic_error_m"].append(float(np.linalg.norm(e.dynamic[cruise], axis=-1).max())
                                                      if cruise.any() else 0.0)
            rows["ramp_s"].append(tr.ramp)
            rows["length_m"].append(float(v * (duration + tr.ramp)))
            rows["peak_acceleration_m_s2"].append(float(math.pi * v / (2 * tr.ramp)))
            runs[kind, v] = run
            done += 1
            if progress is not None:
                progress(done, total)
        out[kind] = rows
    return out, runs


def largest_below(xs, errors, threshold):
    """The largest x (ascending xs) up to which every error is <= threshold, interpolated log-log
    to the crossing; (value, bound): bound "at" (a crossing), "above" (none failed: at least the
    largest x), "below" (the smallest x fails already)."""
    e = np.maximum(np.asarray(errors, float), 1e-300)
    bad = np.flatnonzero(e > threshold)
    if bad.size == 0:
        return float(xs[-1]), "above"
    k = int(bad[0])
    if k == 0:
        return float(xs[0]), "below"
    lx, le = np.log([xs[k - 1], xs[k]]), np.log([e[k - 1], e[k]])
    return float(np.exp(lx[0] + (math.log(threshold) - le[0]) * (lx[1] - lx[0]) / (le[1] - le[0]))), "at"


def move_errors(vm: VirtualMachine, accels, *, mode: str = "encoder"):
    """Moves along x through home with :data:`MOVE_RAMP_S` sin^2 ramps at peak accelerations
    ``accels`` (the cruise speed 2 a T / pi, 50 ms at it: the move's length v (T + 50 ms), 32 mm
    at 1 m/s^2, proportional to a): each move's largest dynamic error while moving (array), and
    the moves' lengths (list, m)."""
    g = vm.geometry
    dt, ramp = vm.model.opt.timestep, MOVE_RAMP_S
    home = kin.home_pose(g).tip
    out, lengths = [], []
    for a in accels:
        v = 2 * a * ramp / math.pi
        length = v * (ramp + 0.05)
        lengths.append(length)
        tr = move_trajectory(g, home - [length / 2, 0, 0], home + [length / 2, 0, 0], v, dt, ramp=ramp, dwell=0.02)
        kin.inverse(g, tr.tips[[0, -1]])
        run = run_trajectory(vm, tr, noise=False)
        out.append(dynamic_error(vm, run, mode=mode).summary()["max_dynamic_error_m"])
    return np.array(out), lengths


def wait_after_move(vm: VirtualMachine, thresholds, *, move_accel: float, mode: str = "encoder"):
    """After a 10 mm move along x through home at peak ``move_accel`` m/s^2 and at most 50 mm/s:
    the time from the move's end until the dynamic error stays below each threshold (0.5 ms
    samples over 0.3 s; NaN: not within it). Returns (the move's record, the waits, (the run,
    its events))."""
    g = vm.geometry
    dt = vm.model.opt.timestep
    home = kin.home_pose(g).tip
    length, v = 0.01, min(0.05, math.sqrt(2 * move_accel * 0.01 / math.pi))
    ramp = math.pi * v / (2 * move_accel)
    dwell = 0.3
    tr = move_trajectory(g, home - [length / 2, 0, 0], home + [length / 2, 0, 0], v, dt, ramp=ramp, dwell=dwell)
    run = run_trajectory(vm, tr, noise=False)
    end = len(tr.times) - round(dwell / dt) - 1
    idx = np.arange(end, len(tr.times), max(1, round(5e-4 / dt)))
    e = np.linalg.norm(dynamic_error(vm, run, mode=mode, index=idx).dynamic, axis=-1)
    waits = []
    for t in thresholds:
        out = np.flatnonzero(e > t)
        if out.size == 0:
            waits.append(0.0)
        elif out[-1] >= len(idx) - 2:
            waits.append(float("nan"))
        else:
            waits.append(float(run.times[idx[out[-1] + 1]] - run.times[end]))
    events = [(end, "the move ends")] + [(int(idx[np.flatnonzero(e > t)[-1] + 1]) if np.any(e > t) else end,
                                          f"dynamic error below {t * 1e9:.3g} nm from here")
                                         for t, w in zip(thresholds, waits) if math.isfinite(w)]
    return {"move_m": length, "speed_m_s": v, "peak_acceleration_m_s2": move_accel, "ramp_s": ramp,
            "max_dynamic_error_after_m": float(e.max())}, waits, (run, events)
