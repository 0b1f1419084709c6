"""Rerun recordings of finished runs (rerun-sdk 0.41), written with ``send_columns``.

Entities:

* ``world`` - right-handed, z up; ``world/machine/world`` the static parts (base, rails)
* ``world/machine/<body>`` - each body's meshes (static, body frame) and its world pose
  (``Transform3D``, per step)
* ``world/probe/tip`` - the true tip (``Points3D``, per step); ``world/probe/estimate`` - the
  micro-CMM's estimate (nominal measuring model on the simulated sensors, per step);
  ``world/probe/trace`` and ``world/probe/planned`` - whole traces (static line strips)
* ``metrics/estimation_error_m``, ``metrics/constraint_residual_m``,
  ``metrics/estimation_error_{x,y,z}_m`` and ``metrics/motor_{a,b,c}_{command,encoder}_m`` (commanded
  vs actual motor positions) - float64 ``Scalars`` (positions are float32 in Rerun: nm-level
  numbers go here); with an ``alarm`` (:func:`errors.fault_statistic` of the run's readings)
  ``metrics/chi2`` and ``metrics/chi2_threshold``, and ``events/alarm`` a ``TextLog`` at every
  step where the alarm goes off (its chi^2 and p-value)
* ``run`` - metadata (``AnyValues``: trajectory, speed, seed, perturbation record, settings)
* ``events`` - ``TextLog``: the run's start, the injected errors, the end with its figures
* ``elastic_x<M>/...`` (:func:`log_elastic`, the elastic twin's statics) - per configuration on the
  ``point`` timeline: ``legs`` the legs' deflected shapes magnified M times (line strips, apex to
  runner), ``legs_unloaded`` the weightless frame's, ``sag`` the tip's sag vector (magnified, an
  arrow from the weightless tip), ``tip``; float64 scalars ``elastic/sag_{x,y,z}_m``
* ``reversal/{plus,minus}/...`` (:func:`write_reversal_rrd`, ``tetracmm dynamics reversal``) - the
  two approaches of one reversal on the ``step``/``sim_time`` timelines: float64 scalars
  ``motor_{a,b,c}_{command,encoder}_m`` (commanded vs actual) and ``tip_{x,y,z}_m`` (the true tip
  minus the point); ``world/reversal_x<M>`` the point and the two approaches' end points at the
  stop, their offsets from the point magnified M times; ``events`` the stops and the reversal
* ``modes/<name>_<k>/...`` (:func:`write_modes_rrd`, ``tetracmm dynamics modes``) - each mode's
  shape animated over one period on the ``mode_phase`` timeline: the legs (pivot to
  tip) with the tip's (and the pivots') motion magnified, the rest pose in grey
* ``vibration_x<M>/...`` (:func:`log_vibration`, a dynamic run of the elastic twin) - on the
  ``step`` timeline every few steps: ``legs`` the legs' shapes with their dynamic deflection (against
  the quasi-static machine at the same motor positions) magnified M times, ``legs_static`` that
  machine's legs; float64 scalars ``metrics/deflection_{x,y,z}_m`` (the tip's, true size)

Timelines: ``step`` (sequence) and ``sim_time`` (duration, s). A blueprint is saved in the file.
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path

import numpy as np

from .quaternions import quat_to_matrix, to_xyzw

__all__ = ["write_rrd", "log_run", "log_elastic", "log_vibration", "VIBRATION_MAGNIFICATION", "body_meshes",
           "open_recording", "APPLICATION_ID", "write_reversal_rrd", "write_modes_rrd"]

APPLICATION_ID = "tetracmm"


def _geom_mesh(model, gid):
    """A geom's surface (vertices in its own frame, faces) or None for types not drawn (the
    primitives trimesh's shapes, made in numpy by :mod:`sim._meshes`)."""
    import mujoco

    from . import _meshes

    t = model.geom_type[gid]
    size = model.geom_size[gid]
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        mid = model.geom_dataid[gid]
        va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return model.mesh_vert[va:va + vn].astype(float), model.mesh_face[fa:fa + fn].astype(np.int64)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return _meshes.icosphere(2, size[0])
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return _meshes.cylinder(size[0], 2 * size[1], 24)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return _meshes.box(2 * size[:3])[:2]
    return None


def body_meshes(model, groups=(0, 1, 2)) -> dict:
    """Every body's geoms merged into one mesh in the body frame: ``{body name: (V, F, rgba)}``."""
    out = {}
    for b in range(model.nbody):
        verts, faces, n = [], [], 0
        rgba = None
        for gid in np.flatnonzero(model.geom_bodyid == b):
            if model.geom_group[gid] not in groups:
                continue
            vf = _geom_mesh(model, gid)
            if vf is None:
                continue
            v, f = vf
            v = v @ quat_to_matrix(model.geom_quat[gid]).T + model.geom_pos[gid]
            verts.append(v)
            faces.append(f + n)
            n += len(v)
            mat = model.geom_matid[gid]
            if rgba is None:
                rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[gid]
        if verts:
            name = model.body(b).name or "world"
            out[name] = (np.concatenate(verts), np.concatenate(faces), np.asarray(rgba, float))
    return out


def _blueprint():
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="machine"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/metrics", name="estimation error and residual (m)"),
                rrb.TextLogView(origin="/events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def open_recording(path, blueprint, recording_id=None):
    """A new recording saved to ``path`` with ``blueprint``; log inside ``with rec:`` (leaving it
    flushes the file and writes its footer). ``recording_id``: its id (default a new UUID; a
    command passes its run id, so the file names the run that wrote it)."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(recording_id or uuid.uuid4()))
    rec.save(str(path), default_blueprint=blueprint)
    return rec


#: the elastic frame's dynamic deflection (tens of um) drawn this many times larger
VIBRATION_MAGNIFICATION = 1000.0


def write_rrd(path, run, vm, geometry, *, metadata: dict | None = None, mode: str = "encoder",
              recording_id=None, covariance=None, alarm=None, events=(), vibration: bool | None = None) -> Path:
    """Write the finished dynamic ``run`` of virtual machine ``vm`` to the ``.rrd`` at ``path``.

    ``geometry`` is the measuring model's (nominal) geometry for the estimate; ``metadata``
    (JSON-serialisable) is added to the ``run`` entity; ``recording_id`` as
    :func:`open_recording`; ``covariance`` the fused mode's weights; ``alarm`` the fault alarm of
    every step (an :class:`errors.FaultStatistic`, or None); ``events``: more ``(step, text)`` for
    the ``events`` log (e.g. the settle instant of ``tetracmm dynamics settle``); ``vibration``
    (None: whenever ``vm`` has the elastic frame and the run its states) the vibrating frame
    (:func:`log_vibration`). Returns the path.
    """
    path = Path(path)
    rec = open_recording(path, _blueprint(), recording_id)
    if vibration is None:
        vibration = vm.elastic and run.qpos is not None
    with rec:
        log_run(rec, run, vm, geometry, metadata=metadata, mode=mode, covariance=covariance, alarm=alarm,
                events=events)
        if vibration:
            log_vibration(rec, run, vm)
    return path


def log_vibration(rec, run, vm, *, magnification: float = VIBRATION_MAGNIFICATION, frames: int = 200) -> str:
    """Log the elastic frame vibrating in a dynamic ``run`` of ``vm`` (elastic, its states
    recorded) at ``frames`` steps evenly over the run: the legs' shapes (:func:`sim.statics.leg_shapes`)
    with their displacement from the quasi-static machine at the same motor positions (the
    encoders') magnified ``magnification`` times, that machine's legs, and the tip's dynamic
    deflection (float64, true size). Moves ``vm``. Returns the entity root, ``vibration_x<M>``."""
    import types

    import rerun as rr

    from .exceptions import SimInputError
    from .statics import equilibria, leg_shapes

    if not vm.elastic or run.qpos is None:
        raise SimInputError("the vibrating frame needs a run of the elastic frame with its states (run.qpos)")
    idx = np.unique(np.linspace(0, run.steps - 1, min(int(frames), run.steps)).astype(int))
    still = equilibria(vm, run.encoders[idx])
    moving = types.SimpleNamespace(motors=run.encoders[idx], qpos=run.qpos[idx])
    shapes = leg_shapes(vm, moving, still, magnification)
    static = leg_shapes(vm, still, still, 1.0)
    root = f"vibration_x{magnification:g}"
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{root}/note", rr.TextDocument(f"The legs' dynamic deflection (against the quasi-static machine at the "
                                            f"same motor positions) magnified {magnification:g} times."), static=True)
    colors = [[230, 120, 40], [60, 160, 230], [120, 200, 80]]
    for j, k in enumerate(idx):
        rec.set_time("step", sequence=int(k))
        rec.set_time("sim_time", duration=float(run.times[k]))
        rec.log(f"{root}/legs", rr.LineStrips3D(list(shapes[j]), colors=colors, radii=0.002))
        rec.log(f"{root}/legs_static", rr.LineStrips3D(list(static[j]), colors=[[150, 150, 150]] * 3, radii=0.001))
    times = [rr.TimeColumn("step", sequence=idx), rr.TimeColumn("sim_time", duration=run.times[idx])]
    deflection = run.tip_true[idx] - still.tip
    for a, name in enumerate("xyz"):
        rec.send_columns(f"metrics/deflection_{name}_m", indexes=times,
                         columns=rr.Scalars.columns(scalars=np.asarray(deflection[:, a], dtype=np.float64)))
    return root


def log_run(rec, run, vm, geometry, *, metadata: dict | None = None, mode: str = "encoder", covariance=None,
            alarm=None, events=()) -> None:
    """Log a finished dynamic run into the open recording ``rec`` (entities: module docstring);
    ``events``: more ``(step, text)`` for the ``events`` log."""
    import rerun as rr

    estimate = run.estimate(geometry, mode, covariance, strict=False)  # NaN where the mode has no answer
    err = estimate - run.tip_true
    err_norm = np.linalg.norm(err, axis=-1)
    estimate = np.where(np.isfinite(estimate), estimate, run.tip_true)  # drawn at the tip there
    n = run.steps
    steps = rr.TimeColumn("step", sequence=np.arange(n))
    simt = rr.TimeColumn("sim_time", duration=run.times)
    idx = [steps, simt]
    meta = {"trajectory": run.trajectory.name, "speed_m_s": run.trajectory.speed,
            "steps": n, "sim_seconds": run.sim_seconds, "wall_seconds": run.wall_seconds,
            "perturbation": vm.perturbation.to_dict(), "seed": vm.seed,
            "settings": run.settings, "measuring_mode": mode,
            "max_constraint_residual_m": float(run.residual.max()),
            "max_estimation_error_m": float(np.nanmax(err_norm))}
    meta.update(metadata or {})
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for name, (v, f, rgba) in body_meshes(vm.model).items():
        color = (np.clip(rgba[:3], 0, 1) * 255).astype(np.uint8)
        rec.log(f"world/machine/{name}", rr.Mesh3D(vertex_positions=v, triangle_indices=f,
                                                   albedo_factor=color), static=True)
    for j, name in enumerate(run.body_names):
        q = to_xyzw(run.body_quat[:, j])
        rec.send_columns(f"world/machine/{name}", indexes=idx,
                         columns=rr.Transform3D.columns(translation=run.body_pos[:, j], quaternion=q))
    rec.send_columns("world/probe/tip", indexes=idx,
                     columns=rr.Points3D.columns(positions=run.tip_true, radii=np.full(n, 0.002)))
    rec.send_columns("world/probe/estimate", indexes=idx,
                     columns=rr.Points3D.columns(positions=estimate, radii=np.full(n, 0.0015)))
    rec.log("world/probe/trace", rr.LineStrips3D([run.tip_true], colors=[[0, 200, 0]]), static=True)
    rec.log("world/probe/planned", rr.LineStrips3D([run.trajectory.tips], colors=[[120, 120, 255]]),
            static=True)
    metrics = {"estimation_error_m": err_norm, "constraint_residual_m": run.residual,
               "estimation_error_x_m": err[:, 0], "estimation_error_y_m": err[:, 1],
               "estimation_error_z_m": err[:, 2]}
    if alarm is not None:
        metrics["chi2"] = alarm.chi2
        metrics["chi2_threshold"] = alarm.threshold
    for j, leg in enumerate("abc"):  # commanded vs actual motor positions (motor coordinates)
        metrics[f"motor_{leg}_command_m"] = run.motors[:, j]
        metrics[f"motor_{leg}_encoder_m"] = run.encoders[:, j]
    for name, values in metrics.items():
        rec.log(f"metrics/{name}", rr.SeriesLines(names=name), static=True)
        rec.send_columns(f"metrics/{name}", indexes=idx,
                         columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
    rec.log("run", rr.AnyValues(**{k: (json.dumps(v) if isinstance(v, (dict, list)) else v)
                                   for k, v in meta.items()}), static=True)
    lines = [f"{run.trajectory.name} at {run.trajectory.speed * 1e3:.3g} mm/s, {n} steps",
             vm.perturbation.describe(),
             f"max constraint residual {run.residual.max():.3e} m, max estimation error "
             f"{np.nanmax(err_norm):.3e} m, {run.real_time_factor:.1f}x real time"]
    at = [0, 0, n - 1]
    for step, text in events:
        if not 0 <= int(step) < n:
            from .exceptions import SimInputError

            raise SimInputError(f"an event's step must be in 0 .. {n - 1}, got {step}")
        at.append(int(step))
        lines.append(str(text))
    rec.send_columns("events", indexes=[rr.TimeColumn("step", sequence=at),
                                        rr.TimeColumn("sim_time", duration=[float(run.times[k]) for k in at])],
                     columns=rr.TextLog.columns(text=lines))
    if alarm is not None and np.any(alarm.alarm):
        k = np.flatnonzero(alarm.alarm)
        rec.send_columns("events/alarm", indexes=[rr.TimeColumn("step", sequence=k),
                                                  rr.TimeColumn("sim_time", duration=run.times[k])],
                         columns=rr.TextLog.columns(
                             text=[f"sensor alarm: chi2 {alarm.chi2[i]:.3g} > {alarm.threshold[i]:.3g} "
                                   f"(p {alarm.p_value[i]:.2e})" for i in k],
                             level=["WARN"] * len(k)))


def log_elastic(rec, shapes, unloaded, unloaded_tips, sag, magnification: float, labels=None) -> str:
    """Log the elastic twin's statics at n configurations into the open recording ``rec``, one per
    step of the ``point`` timeline (1..n): the legs' shapes ``shapes`` (n, 3, k, 3) m, already
    magnified (:func:`sim.statics.leg_shapes`), the weightless legs ``unloaded`` (n, 3, k, 3) and
    tips (n, 3), and the sag vectors (n, 3) m (drawn magnified from the weightless tip).
    Returns the entity root, ``elastic_x<magnification>``."""
    import rerun as rr

    n = len(unloaded_tips)
    root = f"elastic_x{magnification:g}"
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{root}/note", rr.TextDocument(f"Leg shapes and sag vectors magnified {magnification:g} times "
                                            "(the twin's deflection; positions true)."), static=True)
    colors = [[230, 120, 40], [60, 160, 230], [120, 200, 80]]
    # one row per configuration on the point timeline, all sent at once (a log call per row and
    # entity cost 120 calls at the 30 points)
    idx = [rr.TimeColumn("point", sequence=np.arange(1, n + 1))]
    tips = np.asarray(unloaded_tips, dtype=float)
    vectors = magnification * np.asarray(sag, dtype=float)
    red = [[220, 30, 30]] * n
    for name, legs, color, radius in (("legs", shapes, colors, 0.002), ("legs_unloaded", unloaded, [[150, 150, 150]] * 3, 0.001)):
        per_leg = rr.LineStrips3D.columns(strips=[leg for k in range(n) for leg in legs[k]], colors=color * n)
        rec.send_columns(f"{root}/{name}", indexes=idx, columns=[
            *per_leg.partition([3] * n), *rr.LineStrips3D.columns(radii=[radius] * n)])  # one radius a row
    rec.send_columns(f"{root}/sag", indexes=idx, columns=rr.Arrows3D.columns(
        origins=tips, vectors=vectors, colors=red,
        labels=[labels[k] if labels is not None else str(k + 1) for k in range(n)]))
    rec.send_columns(f"{root}/tip", indexes=idx, columns=rr.Points3D.columns(
        positions=tips + vectors, radii=[0.003] * n, colors=red))
    for a, name in enumerate("xyz"):
        rec.send_columns(f"elastic/sag_{name}_m", indexes=idx,
                         columns=rr.Scalars.columns(scalars=np.asarray(sag[:, a], dtype=np.float64)))
    return root


def write_reversal_rrd(path, runs, point, stop_index: int, *, magnification: float = 1e4, metadata=None,
                       recording_id=None) -> Path:
    """Write the two approaches ``runs`` (the + approach first, :func:`sim.reversal`'s ``runs=``)
    onto ``point`` (3,) m to the ``.rrd`` at ``path``: commanded vs actual motors and the tip's
    offset from the point (float64 scalars), the end points at the stop (sample ``stop_index``)
    with their offsets magnified ``magnification`` times, the stops and the reversal as events
    (entities: module docstring). Returns the path."""
    import rerun as rr
    import rerun.blueprint as rrb

    from .exceptions import SimInputError

    if len(runs) != 2:
        raise SimInputError(f"a reversal has two approaches, got {len(runs)} runs")
    p = np.asarray(point, float)
    blueprint = rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin=f"/world/reversal_x{magnification:g}", name="end points (offsets magnified)"),
        rrb.Vertical(rrb.TimeSeriesView(origin="/reversal", name="motors and tip (m)"),
                     rrb.TextLogView(origin="/events", name="events"))), collapse_panels=True)
    rec = open_recording(path, blueprint, recording_id)
    root = f"world/reversal_x{magnification:g}"
    ends = [run.tip_true[stop_index] for run in runs]
    with rec:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for name, run in zip(("plus", "minus"), runs):
            n = run.steps
            idx = [rr.TimeColumn("step", sequence=np.arange(n)), rr.TimeColumn("sim_time", duration=run.times)]
            series = {f"tip_{a}_m": run.tip_true[:, k] - p[k] for k, a in enumerate("xyz")}
            for j, leg in enumerate("abc"):
                series[f"motor_{leg}_command_m"] = run.motors[:, j]
                series[f"motor_{leg}_encoder_m"] = run.encoders[:, j]
            for key, values in series.items():
                rec.log(f"reversal/{name}/{key}", rr.SeriesLines(names=f"{name} {key}"), static=True)
                rec.send_columns(f"reversal/{name}/{key}", indexes=idx,
                                 columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
            rec.log(f"{root}/{name}_approach", rr.LineStrips3D(
                [p + magnification * (run.tip_true[:stop_index + 1] - p)],
                colors=[[40, 160, 40] if name == "plus" else [200, 60, 60]]), static=True)
        rec.log(f"{root}/point", rr.Points3D([p], radii=[2e-4], colors=[[120, 120, 255]], labels=["point"]),
                static=True)
        rec.log(f"{root}/ends", rr.Points3D([p + magnification * (e - p) for e in ends], radii=[2e-4, 2e-4],
                                            colors=[[40, 160, 40], [200, 60, 60]], labels=["+ approach", "- approach"]),
                static=True)
        rev = ends[0] - ends[1]
        text = [f"+ approach stops (tip {np.round((ends[0] - p) * 1e9, 1).tolist()} nm from the point)",
                f"- approach stops (tip {np.round((ends[1] - p) * 1e9, 1).tolist()} nm from the point)",
                f"reversal {np.linalg.norm(rev) * 1e6:.4f} um, vector {np.round(rev * 1e9, 2).tolist()} nm"]
        t_stop = float(runs[0].times[stop_index])
        rec.send_columns("events", indexes=[rr.TimeColumn("step", sequence=[stop_index] * 3),
                                            rr.TimeColumn("sim_time", duration=[t_stop] * 3)],
                         columns=rr.TextLog.columns(text=text))
        if metadata:
            rec.log("run", rr.AnyValues(**{k: (json.dumps(v) if isinstance(v, (dict, list)) else v)
                                           for k, v in metadata.items()}), static=True)
    return Path(path)


def write_modes_rrd(path, tip, pivots, modes, *, frames: int = 32, magnification: float = 0.01,
                    metadata=None, recording_id=None) -> Path:
    """Write mode shapes animated to the ``.rrd`` at ``path``: ``tip`` (3,) m and ``pivots``
    (3, 3) m the rest pose; ``modes`` a list of ``(name, frequency Hz, tip shape (3,), pivot
    shapes (3, 3))`` (unit-scaled shapes; the pivots' zero when the motors are held). Each mode
    moves ``magnification`` m times its shape times ``sin(2 pi k / frames)`` on the ``mode_phase``
    timeline (one period in ``frames`` frames); the legs drawn pivot to tip. Returns the path."""
    import rerun as rr
    import rerun.blueprint as rrb

    tip = np.asarray(tip, float)
    piv = np.asarray(pivots, float)
    blueprint = rrb.Blueprint(rrb.Spatial3DView(origin="/modes", name=f"mode shapes (x {magnification:g} m)"),
                              collapse_panels=True)
    rec = open_recording(path, blueprint, recording_id)
    with rec:
        rec.log("modes", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("modes/note", rr.TextDocument(f"Each mode's shape (unit tip motion) scaled to {magnification:g} m "
                                              "and animated over one period on the mode_phase timeline."), static=True)
        for k, (name, freq, shape, pivot_shape) in enumerate(modes):
            ent = f"modes/{name}_{freq:.2f}Hz"
            rec.log(f"{ent}/rest", rr.LineStrips3D([[pv, tip] for pv in piv], colors=[[150, 150, 150]] * 3,
                                                   radii=5e-4), static=True)
            ps = np.zeros((3, 3)) if pivot_shape is None else np.asarray(pivot_shape, float)
            for f in range(frames):
                rec.set_time("mode_phase", sequence=f)
                s = magnification * np.sin(2 * np.pi * f / frames)
                t_k = tip + s * np.asarray(shape, float)
                p_k = piv + s * ps
                rec.log(f"{ent}/legs", rr.LineStrips3D([[pv, t_k] for pv in p_k],
                                                       colors=[[230, 120, 40], [60, 160, 230], [120, 200, 80]],
                                                       radii=1e-3))
                rec.log(f"{ent}/tip", rr.Points3D([t_k], radii=[2e-3], colors=[[220, 30, 30]],
                                                  labels=[f"{name} {freq:.2f} Hz"]))
        if metadata:
            rec.log("run", rr.AnyValues(**{k: (json.dumps(v) if isinstance(v, (dict, list)) else v)
                                           for k, v in metadata.items()}), static=True)
    return Path(path)
