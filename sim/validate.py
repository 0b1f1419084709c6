"""``tetracmm validate``: every check of :mod:`sim.validation` and :mod:`sim.ensemble`, one result.

:func:`run_validation` runs the nominal agreement, the column check (both modes), the
ensembles (actual, then design values) and the 30-point experiment, and
:func:`write_validation_rrd` logs them to one ``.rrd``. Numbers only: the report and the
figures are made by the command line (``scripts/cmd_validate.py``).
"""

from __future__ import annotations

import dataclasses
import time
import uuid
from pathlib import Path

import numpy as np

from errors import ellipsoid_axes
from kinematics import Geometry, measuring_points

from .ensemble import EnsembleCheck, Points30, ensemble_check, points30_experiment
from .validation import ColumnCheck, NominalAgreement, column_check, nominal_agreement

__all__ = ["Validation", "run_validation", "write_validation_rrd", "DEFAULT_MACHINES"]

DEFAULT_MACHINES = 500


@dataclasses.dataclass(frozen=True, eq=False)
class Validation:
    """All checks of one validation run (SI)."""

    settings: dict
    nominal: NominalAgreement
    columns: ColumnCheck
    ensembles: tuple  # EnsembleCheck per Table 1 column (actual, design)
    points30: Points30
    wall_seconds: float

    @property
    def checks(self) -> dict:
        """check name -> passed."""
        out = {"nominal agreement": self.nominal.passed, "Jacobian column by column": self.columns.passed}
        for e in self.ensembles:
            out[f"ensemble, {e.table} values"] = e.passed
        return out

    @property
    def passed(self) -> bool:
        return all(self.checks.values())

    def to_dict(self) -> dict:
        """JSON-ready: ``passed``, ``nominal_max_error_m``, ``columns``, ``ensemble``, ``points30``, ..."""
        ens = {e.table: e for e in self.ensembles}

        def per_point(e: EnsembleCheck):
            return [{"point": i + 1, "ratio_sim_over_am": e.ratio_sim_over_am[i].tolist(),
                     "ci99": e.ci[i].tolist(), "ci99_simultaneous": e.ci_simultaneous[i].tolist(),
                     "ratio_sim_over_mc": e.ratio_sim_over_mc[i].tolist(),
                     "sim_sigma_m": e.sim_sigma[i].tolist(), "am_sigma_m": e.am_sigma[i].tolist(),
                     "mc_sigma_m": e.mc_sigma[i].tolist()} for i in range(len(e.ratio_sim_over_am))]

        p = self.points30
        return {
            "passed": self.passed,
            "checks": self.checks,
            "settings": self.settings,
            "wall_seconds": self.wall_seconds,
            "nominal_max_error_m": max(self.nominal.quasi_static_max.values()),
            "nominal": self.nominal.to_dict(),
            "columns": dict(self.columns.worst["encoder"]),
            "columns_paper": dict(self.columns.worst.get("paper", {})),
            "column_check": self.columns.to_dict(),
            "ensemble": per_point(ens["actual"]) if "actual" in ens else [],
            "ensemble_design": per_point(ens["design"]) if "design" in ens else [],
            "ensemble_summary": {t: {k: v for k, v in e.to_dict().items()
                                     if k in ("table", "mode", "machines", "seed", "confidence", "contains_one",
                                              "explained_by", "am_change", "passed")}
                                 for t, e in ens.items()},
            "points30": [{"point": i + 1, "tip": p.tips[i].tolist(),
                          "error_vs_master_m": float(p.error_vs_master[i]),
                          "error_vs_truth_m": float(p.error_vs_truth[i]),
                          "am_3sigma_m": float(p.am_3sigma[i]), "mc_3sigma_m": float(p.mc_3sigma[i])}
                         for i in range(len(p.tips))],
            "points30_outside_budget": p.outside,
            "points30_perturbation": p.perturbation,
        }


def run_validation(geometry: Geometry, *, machines: int = DEFAULT_MACHINES, seed: int = 0, points=None,
                   configurations: int = 200, mc_trials: int = 10_000, tables=("actual", "design"),
                   progress=None) -> Validation:
    """Run every check. ``points``: the measuring points (default the 30 of
    :func:`kinematics.measuring_points`); ``progress(stage, done, total)`` reports each stage."""
    t0 = time.perf_counter()
    tips = measuring_points(geometry) if points is None else np.asarray(points, float)

    def stage(name):
        return (lambda done, total: progress(name, done, total)) if progress else None

    nominal = nominal_agreement(geometry, configurations=configurations, seed=seed,
                                progress=stage("nominal agreement"))
    columns = column_check(geometry, tips, progress=stage("column check"))
    ensembles = tuple(ensemble_check(geometry, tips, table=t, machines=machines, seed=seed, mc_trials=mc_trials,
                                     progress=stage(f"ensemble ({t})")) for t in tables)
    p30 = points30_experiment(geometry, tips, seed=seed, mc_trials=mc_trials)
    settings = {"machines": machines, "seed": seed, "points": len(tips), "configurations": configurations,
                "mc_trials": mc_trials, "tables": list(tables), "mode": "encoder",
                "column_delta_m": columns.delta, "geometry": geometry.source or geometry.name}
    return Validation(settings=settings, nominal=nominal, columns=columns, ensembles=ensembles,
                      points30=p30, wall_seconds=time.perf_counter() - t0)


def _blueprint():
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/world", name="machine and dynamic run"),
                rrb.Spatial3DView(origin="/points30_x1000", name="30 points: errors and 3σ ellipsoids x1000"),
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


def _quat_xyzw(v):
    from scipy.spatial.transform import Rotation

    v = np.array(v, float)
    if np.linalg.det(v) < 0:
        v[:, 0] *= -1.0
    return Rotation.from_matrix(v).as_quat()


def write_validation_rrd(path, result: Validation, geometry: Geometry, *, magnify: float = 1000.0) -> Path:
    """Log a validation to ``path``: the nominal dynamic run (machine, tip, estimate, error and
    residual scalars), the 30 points with the micro-CMM's and master's readings and the AM 3σ
    ellipsoids (true size under ``world/probe``, magnified ``magnify`` times about each point
    under ``points30_x1000``), and per-point float64 scalars on the ``point`` timeline."""
    import rerun as rr

    from .rrd import APPLICATION_ID, log_run

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    rec.save(str(path), default_blueprint=_blueprint())
    p = result.points30
    half, axes = ellipsoid_axes(p.budget.am.covariance, k=3.0)  # 3 sigma
    quats = np.stack([_quat_xyzw(m) for m in axes])
    with rec:
        log_run(rec, result.nominal.run, result.nominal.machine, geometry,
                metadata={"validation": "nominal agreement (unperturbed machine)"})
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
                series[f"ensemble_{e.table}/ratio_sim_over_am_{name}"] = e.ratio_sim_over_am[:, a]
        for name, values in series.items():
            rec.send_columns(f"validation/{name}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
        summary = result.to_dict()
        rec.log("validation/summary", rr.AnyValues(
            passed=bool(result.passed), checks=str(result.checks), settings=str(result.settings),
            nominal_max_error_m=float(summary["nominal_max_error_m"]),
            columns=str(summary["columns"])), static=True)
        rec.log("events", rr.TextLog("validation: " + ", ".join(
            f"{n} {'passed' if ok else 'FAILED'}" for n, ok in result.checks.items())), static=True)
    return path
