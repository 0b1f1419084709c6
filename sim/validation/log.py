"""The Rerun log of a validation run (``validation.rrd``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from errors import ellipsoid_axes
from kinematics import Geometry

from ..quaternions import axes_to_xyzw
from ..rrd import log_elastic, log_run, open_recording
from ..statics import leg_shapes
from .run import Validation

__all__ = ["write_validation_rrd", "ValidationRecording"]


def _blueprint():
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/world", name="machine and dynamic run"),
                rrb.Spatial3DView(origin="/points30_x1000", name="30 points: errors and 3σ ellipsoids x1000"),
                rrb.Spatial3DView(origin="/elastic_x1000", name="elastic frame: legs and gravity sag x1000"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/metrics", name="dynamic run (m)"),
                rrb.TimeSeriesView(origin="/validation", name="per point (m / ratio)"),
                rrb.TextLogView(origin="/events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class ValidationRecording:
    """A ``validation.rrd`` being written (:func:`write_validation_rrd`): opened, and the nominal
    dynamic run logged (:meth:`log_nominal`), before the rest of the result exists (e.g. on a
    thread while the other checks run); :meth:`finish` logs the rest and closes the file."""

    def __init__(self, path, geometry: Geometry, recording_id=None):
        self.path, self.geometry = Path(path), geometry
        self.rec = open_recording(self.path, _blueprint(), recording_id)
        self.nominal_logged = False

    def log_nominal(self, nominal) -> None:
        """The nominal agreement's dynamic run (machine, tip, estimate, error and residual scalars)."""
        machine = nominal.machine
        if machine is None:  # a result sent to a worker: the nominal machine, rebuilt here
            from .. import VirtualMachine

            machine = VirtualMachine(self.geometry)
        log_run(self.rec, nominal.run, machine, self.geometry,
                metadata={"validation": "nominal agreement (unperturbed machine)"})
        self.nominal_logged = True

    def finish(self, result: Validation, *, magnify: float = 1000.0) -> Path:
        """Log the rest of ``result`` (the nominal run too if not logged yet) and close the file."""
        import rerun as rr

        rec, geometry = self.rec, self.geometry
        p = result.points30
        half, axes = ellipsoid_axes(p.budget.am.covariance, k=3.0)  # 3 sigma
        quats = np.stack([axes_to_xyzw(m) for m in axes])
        with rec:
            if not self.nominal_logged:
                self.log_nominal(result.nominal)
            rec.log("world/probe/points30", rr.Points3D(p.tips, radii=0.003, colors=[[230, 60, 60]],
                                                        labels=[str(i + 1) for i in range(len(p.tips))]), static=True)
            rec.log("world/probe/ellipsoid", rr.Ellipsoids3D(centers=p.tips, half_sizes=half,
                                                             quaternions=[rr.Quaternion(xyzw=q) for q in quats]),
                    static=True)
            k = magnify
            rec.log("points30_x1000", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            rec.log("points30_x1000/nominal", rr.Points3D(p.tips, radii=0.002, colors=[[120, 120, 120]],
                                                          labels=[str(i + 1) for i in range(len(p.tips))]), static=True)
            rec.log("points30_x1000/micro_cmm", rr.Points3D(p.tips + k * (p.micro_cmm - p.tips), radii=0.002,
                                                            colors=[[40, 120, 230]]), static=True)
            rec.log("points30_x1000/master_cmm", rr.Points3D(p.tips + k * (p.master_cmm - p.tips), radii=0.002,
                                                             colors=[[40, 180, 60]]), static=True)
            rec.log("points30_x1000/am_3sigma", rr.Ellipsoids3D(centers=p.tips, half_sizes=k * half,
                                                                quaternions=[rr.Quaternion(xyzw=q) for q in quats]),
                    static=True)
            idx = [rr.TimeColumn("point", sequence=np.arange(1, len(p.tips) + 1))]
            series = {"points30/error_vs_master_m": p.error_vs_master, "points30/am_3sigma_m": p.am_3sigma,
                      "points30/mc_3sigma_m": p.mc_3sigma}
            for e in result.ensembles:
                for a, name in enumerate("xyz"):
                    mode = "" if e.mode == "encoder" else f"_{e.mode}"  # one series per column and mode
                    series[f"ensemble_{e.values}{mode}/ratio_sim_over_am_{name}"] = e.ratio_sim_over_am[:, a]
            for name, values in series.items():
                rec.send_columns(f"validation/{name}", indexes=idx,
                                 columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
            el = result.elastic
            if el is not None and el.states:
                from .. import VirtualMachine

                loaded, weightless = el.states
                vm = VirtualMachine(geometry, frame="elastic", bearings=False)
                log_elastic(rec, leg_shapes(vm, loaded, weightless, magnify), leg_shapes(vm, weightless, weightless, magnify),
                            weightless.tip, loaded.tip - weightless.tip, magnify)
            summary = result.to_dict()
            rec.log("validation/summary", rr.AnyValues(
                passed=bool(result.passed), checks=str(result.checks), settings=str(result.settings),
                nominal_max_error_m=float(summary["nominal_max_error_m"]),
                columns=str(summary["columns"])), static=True)
            rec.log("events", rr.TextLog("validation: " + ", ".join(
                f"{n} {'passed' if ok else 'FAILED'}" for n, ok in result.checks.items())), static=True)
        return self.path


def write_validation_rrd(path, result: Validation, geometry: Geometry, *, magnify: float = 1000.0,
                         recording_id=None, recording: ValidationRecording | None = None) -> Path:
    """Log a validation to ``path``: the nominal dynamic run (machine, tip, estimate, error and
    residual scalars), the 30 points with the micro-CMM's and master's readings and the AM 3σ
    ellipsoids (true size under ``world/probe``, magnified ``magnify`` times about each point
    under ``points30_x1000``), the elastic frame's deflected legs and gravity sag at the points
    (bearings rigid, magnified ``magnify`` times under ``elastic_x1000``, :func:`sim.log_elastic`),
    and per-point float64 scalars on the ``point`` timeline.
    ``recording_id`` as :func:`sim.open_recording`; ``recording``: the file already opened (and
    perhaps its nominal run logged) as a :class:`ValidationRecording` (then ``path`` and
    ``recording_id`` are its own)."""
    recording = ValidationRecording(path, geometry, recording_id) if recording is None else recording
    return recording.finish(result, magnify=magnify)
