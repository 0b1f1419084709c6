"""Does calibration pay off? The paper's procedure and the full calibration on seeded machines.

:func:`calibrate_machine` runs both calibrations on one machine and measures, on held-out
poses in the design cube, the micro-CMM's error against the truth: systematic (the sensors'
random noise off) for the nominal, paper-calibrated and fully calibrated geometry, and with
the noise on for the full calibration, next to what the noise alone predicts through the
error model (Eq 10) and what the calibrated parameter covariance predicts for the
systematic remainder. :func:`payoff_study` repeats it over seeds and checks the identified
minus true parameters against the predicted covariance (normalised errors).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from errors.calibration import BORE_NAMES, GEOMETRY_PARAMETER_NAMES, calibrated_readings, parameter_scale
from kinematics import MODES, Geometry

from .machines import KinematicMachine, held_out_poses
from ..exceptions import CalibrationInputError
from .procedure import IDENTIFICATIONS, calibration_data, evaluate, identify, noise_floor, paper_procedure, predicted_rms

__all__ = ["MachineReport", "calibrate_machine", "StudyResult", "payoff_study", "study_task"]


@dataclasses.dataclass(frozen=True, eq=False)
class MachineReport:
    """Both calibrations of one machine and their pay-off (SI; errors are |estimate - truth|).

    ``paper`` (sim.calibration.PaperResult), ``full`` (errors.calibration.Calibration),
    ``truth`` (21,) or None, ``rms_*``/``max_*`` m, ``predicted_full_m`` the systematic RMS the
    full calibration's covariance predicts, ``rms_noise_floor_m`` the RMS the sensors' noise
    alone predicts, ``normalised`` (21,) (identified - true)/sigma of the full calibration.
    """

    paper: object
    full: object
    motors: np.ndarray
    truth: np.ndarray | None
    rms_before_m: float
    max_before_m: float
    rms_after_paper_m: float
    max_after_paper_m: float
    rms_after_full_m: float
    max_after_full_m: float
    predicted_full_m: float
    rms_after_full_noisy_m: float
    rms_noise_floor_m: float
    normalised: np.ndarray | None
    rms_after_full_by_mode_m: dict = None  # mode -> RMS held-out error of the noisy readings with the
    #                                        calibrated geometry and bore offsets (errors.calibration.CalibratedReadings)
    identification: str = "encoder"  # the equations of ``full`` (sim.calibration.IDENTIFICATIONS)
    calibrations: dict = None  # with a fused identification: every identification of the same data
    #                            (encoder, fused, self) and its held-out errors, side by side

    def to_dict(self) -> dict:
        """The JSON of ``tetracmm calibrate`` (SI; parameters by name)."""
        full = self.full
        named = lambda v: {k: float(x) for k, x in zip(GEOMETRY_PARAMETER_NAMES, v)}  # noqa: E731
        ident = full.identifiability
        noisy, floor = self.rms_after_full_noisy_m, self.rms_noise_floor_m
        return {
            "identified": named(full.vector),
            "truth": None if self.truth is None else named(self.truth),
            "sigma": named(full.sigma),
            "paper": {"identified": named(self.paper.vector), "sigma": named(self.paper.sigma),
                      "ball_o_measured": self.paper.ball_o.tolist(),
                      "pivot_sphere_fits": self.paper.pivots_fit.tolist(),
                      "pivot_sphere_fits_sigma": self.paper.pivots_fit_sigma.tolist(),
                      "dead_distance_sd": self.paper.dead_distance_sigma.tolist(),
                      "leg_angles_sigma": self.paper.leg_angles_sigma.tolist(),
                      "path_residual_sd": self.paper.path_residual_sd.tolist()},
            "paper_comparison": self.paper.comparison(),
            "bore_offsets": None if full.bore is None else dict(zip(BORE_NAMES, full.bore.tolist())),
            "bore_offsets_sigma": None if full.bore is None else dict(zip(BORE_NAMES, full.bore_sigma.tolist())),
            "condition_number": ident.condition_number,
            "singular_values": ident.singular_values.tolist(),
            "fixed": list(ident.fixed),
            "unidentifiable_combinations": ident.combinations,
            "chi2_per_dof": full.chi2_per_dof,
            "poses": len(self.motors),
            "rms_before_m": self.rms_before_m, "max_before_m": self.max_before_m,
            "rms_after_paper_m": self.rms_after_paper_m, "max_after_paper_m": self.max_after_paper_m,
            "rms_after_full_m": self.rms_after_full_m, "max_after_full_m": self.max_after_full_m,
            "rms_after_full_predicted_m": self.predicted_full_m,
            "rms_after_full_noisy_m": noisy, "rms_noise_floor_m": floor,
            "noisy_over_noise_floor": noisy / floor if floor > 0 else None,
            "rms_after_full_by_mode_m": self.rms_after_full_by_mode_m,
            "identification": self.identification,
            "identified_with": full.residuals,
            "calibrations": self.calibrations,
        }


def _by_mode(cal, noisy, machine) -> dict | None:
    """Every mode's RMS held-out error on the noisy readings with the calibrated geometry and
    bore offsets (None without bore offsets)."""
    if cal.bore is None:
        return None
    noise = np.r_[np.full(3, machine.sigma_encoder), np.full(3, machine.sigma_laser)]
    cr = calibrated_readings(cal, noise=np.maximum(noise, 1e-9))
    out = {}
    for mode in MODES:
        e = np.linalg.norm(cr.tip(noisy.encoders, noisy.lasers, mode) - noisy.tip, axis=-1)
        out[mode] = float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2))) if np.any(np.isfinite(e)) else None
    return out


def _rigid_rms(est, true) -> float:
    """RMS of |est - true| (n, 3) after the best rigid motion of ``est`` onto ``true`` (Kabsch)."""
    ok = np.all(np.isfinite(est), -1)
    e, t = est[ok], true[ok]
    em, tm = e.mean(0), t.mean(0)
    u, _, vt = np.linalg.svd((e - em).T @ (t - tm))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return float(np.sqrt(np.mean(np.sum(((e - em) @ r.T + tm - t) ** 2, -1))))


def _summary(cal, quiet, noisy, machine, truth, nominal) -> dict:
    """One identification's statement and held-out errors (JSON-ready, SI)."""
    ident = cal.identifiability
    free = cal.sigma > 0
    err = None if truth is None else (cal.vector - truth) * parameter_scale(nominal)
    return {"identified_with": cal.residuals, "rank": int(ident.rank), "parameters": len(ident.names),
            "fixed": list(ident.fixed), "unidentifiable_combinations": ident.combinations,
            "chi2_per_dof": cal.chi2_per_dof,
            "parameter_error_rms_m": None if err is None else float(np.sqrt(np.mean(err[free] ** 2))),
            "rms_after_full_m": evaluate(cal.geometry, quiet).rms,
            "rms_after_full_noisy_m": evaluate(cal.geometry, noisy).rms,
            "rms_after_full_by_mode_m": _by_mode(cal, noisy, machine),
            # the fused mode's noisy held-out tips, best rigidly moved onto the truth: the error a
            # calibration leaves up to the machine's placement (what a reference alone can fix)
            "rms_after_full_fused_rigid_m": (None if cal.bore is None else _rigid_rms(
                calibrated_readings(cal, noise=np.maximum(np.r_[np.full(3, machine.sigma_encoder),
                                                                np.full(3, machine.sigma_laser)], 1e-9)).tip(
                    noisy.encoders, noisy.lasers, "fused"), noisy.tip))}


def calibrate_machine(machine, *, poses: int = 60, repeats: int = 10, held_out: int = 200,
                      rng: np.random.Generator | None = None, paper_kwargs=None,
                      bore_offsets: bool = True, identification: str = "encoder",
                      compare: bool = True) -> MachineReport:
    """Paper procedure and full calibration of ``machine`` (a TruthMachine) and their pay-off.

    ``identification`` (:data:`~.procedure.IDENTIFICATIONS`) chooses the full calibration's
    equations; with ``"fused"`` or ``"self"`` the same measurements are also identified the other
    ways (``calibrations``: encoder, fused, self; ``compare=False``: not), so their held-out errors
    compare on one machine.
    """
    if identification not in IDENTIFICATIONS:
        raise CalibrationInputError(f"identification must be one of {IDENTIFICATIONS}, got {identification!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    g0: Geometry = machine.nominal
    paper = paper_procedure(machine, rng=rng, **(paper_kwargs or {}))
    data, motors = calibration_data(machine, poses=poses, repeats=repeats, rng=rng)
    name = f"{g0.name} (calibrated: full, {len(motors)} poses)"

    def named(cal):
        return dataclasses.replace(cal, geometry=cal.geometry.with_changes(name=name))

    full = named(identify(g0, data, identification, bore_offsets=bore_offsets))
    ho = held_out_poses(g0, held_out, rng)
    quiet, noisy = machine.run(ho, noise=False), machine.run(ho, noise=True)
    before, after_paper, after_full = (evaluate(g, quiet) for g in (g0, paper.geometry, full.geometry))
    floor_cov = noise_floor(full.geometry, noisy, machine.sigma_laser, machine.sigma_encoder)
    truth = machine.truth_vector() if hasattr(machine, "truth_vector") else None
    with np.errstate(divide="ignore", invalid="ignore"):
        normalised = None if truth is None else np.where(full.sigma > 0, (full.vector - truth) / full.sigma, np.nan)
    calibrations = None
    if identification != "encoder" and compare:
        cals = {k: (full if k == identification else named(identify(g0, data, k, bore_offsets=bore_offsets)))
                for k in IDENTIFICATIONS}
        calibrations = {k: _summary(c, quiet, noisy, machine, truth, g0) for k, c in cals.items()}
    return MachineReport(
        paper=paper, full=full, motors=motors, truth=truth, rms_after_full_by_mode_m=_by_mode(full, noisy, machine),
        rms_before_m=before.rms, max_before_m=before.max,
        rms_after_paper_m=after_paper.rms, max_after_paper_m=after_paper.max,
        rms_after_full_m=after_full.rms, max_after_full_m=after_full.max,
        predicted_full_m=predicted_rms(full.geometry, quiet, full.covariance),
        rms_after_full_noisy_m=evaluate(full.geometry, noisy).rms,
        rms_noise_floor_m=float(np.sqrt(np.mean(np.trace(floor_cov, axis1=-2, axis2=-1)))),
        normalised=normalised, identification=identification, calibrations=calibrations)


@dataclasses.dataclass(frozen=True, eq=False)
class StudyResult:
    """:func:`payoff_study` over ``seeds``: per-machine arrays (m) and the normalised errors.

    ``normalised`` (machines, 21) (identified - true)/sigma; ``chi2`` (machines,) the
    Mahalanobis distance of identified - true under the full covariance over the free
    parameters (chi^2 with ``chi2_dof`` degrees of freedom if the covariance is right).
    """

    seeds: np.ndarray
    rms_before_m: np.ndarray
    rms_after_paper_m: np.ndarray
    rms_after_full_m: np.ndarray
    max_after_full_m: np.ndarray
    predicted_full_m: np.ndarray
    rms_after_full_noisy_m: np.ndarray
    rms_noise_floor_m: np.ndarray
    normalised: np.ndarray
    chi2: np.ndarray
    chi2_dof: np.ndarray  # (machines,) the free parameters of each calibration
    path_residual_sd_m: np.ndarray | None = None  # (machines, 3, 2): the paper procedure's §5.4 figure
    dead_distance_sd_m: np.ndarray | None = None  # (machines, 3): its §5.6 figure

    def paper_comparison(self) -> dict:
        """The paper procedure's two figures over the machines (median, min, max per leg and axis)
        beside the paper's (:data:`~sim.calibration.procedure.PAPER_FIGURES`)."""
        from .procedure import PAPER_FIGURES

        def stats(a):
            return {"median": np.median(a, axis=0).tolist(), "min": np.min(a, axis=0).tolist(),
                    "max": np.max(a, axis=0).tolist()}

        path, dead = self.path_residual_sd_m, self.dead_distance_sd_m
        paper_path = np.array(PAPER_FIGURES["path_residual_sd_m"])
        paper_dead = np.array(PAPER_FIGURES["dead_distance_sd_m"])
        return {"machines": int(len(self.seeds)), "path_residual_sd_m": stats(path), "dead_distance_sd_m": stats(dead),
                "paper": {"path_residual_sd_m": paper_path.tolist(), "dead_distance_sd_m": paper_dead.tolist(),
                          "source": PAPER_FIGURES["source"]},
                "median_ratio": {"path_residual_sd": (np.median(path, axis=0) / paper_path).tolist(),
                                 "dead_distance_sd": (np.median(dead, axis=0) / paper_dead).tolist()},
                "layout": "path_residual_sd_m[leg][x, y], legs a, b, c"}

    def to_dict(self) -> dict:
        """Medians, ratios and the normalised-error statistics (JSON-ready)."""
        med = lambda a: float(np.median(a))  # noqa: E731
        z = self.normalised
        return {
            "machines": int(len(self.seeds)),
            "rms_before_m_median": med(self.rms_before_m),
            "rms_after_paper_m_median": med(self.rms_after_paper_m),
            "rms_after_full_m_median": med(self.rms_after_full_m),
            "rms_after_full_m_rms": float(np.sqrt(np.mean(self.rms_after_full_m ** 2))),
            "predicted_full_m_rms": float(np.sqrt(np.mean(self.predicted_full_m ** 2))),
            "max_after_full_m_max": float(np.max(self.max_after_full_m)),
            "reduction_full_vs_nominal_median": med(self.rms_before_m / self.rms_after_full_m),
            "reduction_full_vs_nominal_min": float(np.min(self.rms_before_m / self.rms_after_full_m)),
            "reduction_of_pooled_rms": float(np.sqrt(np.mean(self.rms_before_m ** 2) / np.mean(self.rms_after_full_m ** 2))),
            "noisy_over_floor_median": med(self.rms_after_full_noisy_m / self.rms_noise_floor_m),
            "noisy_over_floor_max": float(np.max(self.rms_after_full_noisy_m / self.rms_noise_floor_m)),
            "normalised_variance": float(np.nanvar(z)),
            "normalised_variance_per_parameter": dict(zip(GEOMETRY_PARAMETER_NAMES, np.nanvar(z, axis=0).tolist())),
            "chi2_mean": float(np.mean(self.chi2)), "chi2_dof": float(np.mean(self.chi2_dof)),
            "paper_comparison": None if self.path_residual_sd_m is None else self.paper_comparison(),
        }


def study_task(seed, nominal: Geometry, values: str, poses: int, repeats: int, held_out: int, bore_offsets: bool,
               make: Callable, identification: str = "encoder") -> tuple:
    """One machine of :func:`payoff_study` (a task): its rows, chi-square, free parameters and
    normalised errors. The machine and all its noise come from ``default_rng(seed)``."""
    rng = np.random.default_rng(int(seed))
    machine = make(nominal, values, rng)
    rep = calibrate_machine(machine, poses=poses, repeats=repeats, held_out=held_out, rng=rng,
                            bore_offsets=bore_offsets, identification=identification, compare=False)
    row = [rep.rms_before_m, rep.rms_after_paper_m, rep.rms_after_full_m, rep.max_after_full_m,
           rep.predicted_full_m, rep.rms_after_full_noisy_m, rep.rms_noise_floor_m]
    scale = parameter_scale(nominal)
    free = rep.full.sigma > 0
    d = (rep.full.vector - rep.truth)[free] * scale[free]
    cov = rep.full.covariance[np.ix_(free, free)] * np.outer(scale[free], scale[free])
    return (row, float(d @ np.linalg.solve(cov, d)), int(free.sum()), rep.normalised,
            rep.paper.path_residual_sd, rep.paper.dead_distance_sigma)


def payoff_study(nominal: Geometry, *, values: str = "actual", seeds=range(50), poses: int = 60,
                 repeats: int = 10, held_out: int = 100, bore_offsets: bool = True,
                 machine_factory: Callable | None = None, progress: Callable | None = None,
                 executor=None, identification: str = "encoder") -> StudyResult:
    """:func:`calibrate_machine` on one seeded machine per seed (``machine_factory(nominal, values, rng)``,
    :meth:`KinematicMachine.draw` by default); ``progress(done, total)`` is called per machine.
    ``executor`` (:func:`sim.executor`) runs the machines as tasks (:func:`study_task`; the
    factory must then pickle, as the machines' ``draw`` class methods do); the numbers are the same.
    ``identification`` the full calibrations' equations (:data:`~.procedure.IDENTIFICATIONS`)."""
    make = machine_factory or KinematicMachine.draw
    seeds = np.array(list(seeds))
    args = (nominal, values, poses, repeats, held_out, bore_offsets, make, identification)
    if executor is None:
        parts = []
        for k, seed in enumerate(seeds):
            parts.append(study_task(int(seed), *args))
            if progress:
                progress(k + 1, len(seeds))
    else:
        parts = executor.map(study_task, [int(v) for v in seeds], *args, progress=progress)
    rows = [p[0] for p in parts]
    chi2 = [p[1] for p in parts]
    dof = [p[2] for p in parts]
    zs = [p[3] for p in parts]
    r = np.array(rows).T
    return StudyResult(seeds=seeds, rms_before_m=r[0], rms_after_paper_m=r[1], rms_after_full_m=r[2],
                       max_after_full_m=r[3], predicted_full_m=r[4], rms_after_full_noisy_m=r[5],
                       rms_noise_floor_m=r[6], normalised=np.array(zs), chi2=np.array(chi2),
                       chi2_dof=np.array(dof), path_residual_sd_m=np.array([p[4] for p in parts]),
                       dead_distance_sd_m=np.array([p[5] for p in parts]))
