"""The sensor-fault alarm on the twin (issue 13): detection power against false-alarm rate.

Machines drawn from a Table 1 column, each measuring one of the points (machine k at point
k mod n) quasi-statically with its random parts, once fault-free and once with each fault
(:class:`sim.faults.Fault`: a laser bias, a laser dropout, an encoder count error, a backlash
jump) with the same random stream, so the two readings differ by the fault alone. The alarm
(:func:`errors.fault_statistic`: the fused residual's chi^2, 3 degrees of freedom, 2 after a
dropout) fires where chi^2 exceeds its ``1 - alpha`` quantile; per fault, size and alpha the
ROC row is the fault-free machines' alarm fraction (``false_alarm_rate``) and the faulty
machines' (``power``), each with its Clopper-Pearson interval, beside the first-order power
:func:`errors.detection_power` (the noncentral chi^2 of the bias the fault puts on the readings,
averaged over the machines' points).

Two machines, and the covariance each alarm uses:

``calibrated=False`` (uncalibrated)
    The whole Table 1 random: the drawn machine as it is, the alarm's covariance the readings'
    covariance of the column's input model (every source, systematic parts included), the fused
    mode's weights.
``calibrated=True`` (geometry known)
    The machine's systematic parts known, as a calibration would make them (here exactly: the
    calibration's own covariance left out, an idealisation): the machine carries only its random
    parts (the draw's systematic values set to 0), and the alarm's covariance is theirs, the
    input model with each source scaled by the square root of its random share (the per-reading
    noise: the lasers' ed and the motors' backlash em).

:func:`calibrated_alarm` then judges the alarm on one machine calibrated on the twin, the
covariance its calibration's (:class:`errors.calibration.CalibratedReadings`), not known exactly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from errors import InputModel, NominalState, ReadingModel, detection_power, fault_statistic
from kinematics import LEGS, Geometry, inverse, lengths_from_lasers, measuring_points

from .. import Perturbation, SimInputError, task_seeds
from ..faults import Fault, measure_with_fault
from ._scipy import stats as _stats

__all__ = ["FaultROC", "fault_roc", "CalibratedAlarm", "calibrated_alarm", "CALIBRATED_FAULTS", "random_part", "noise_model", "DEFAULT_FAULTS", "DEFAULT_ALPHAS",
           "clopper_pearson"]

#: the faults and sizes of the study (m; the dropout has none)
DEFAULT_FAULTS = (("laser_bias", (5e-6, 20e-6, 50e-6, 100e-6, 200e-6)), ("laser_dropout", (None,)),
                  ("encoder_count", (5e-6, 20e-6, 50e-6, 100e-6, 200e-6)),
                  ("backlash_jump", (10e-6, 40e-6, 100e-6, 200e-6, 400e-6)))
#: the false-alarm rates of the ROC's points
DEFAULT_ALPHAS = (0.001, 0.01, 0.05)
_CONFIDENCE = 0.99


def clopper_pearson(k: int, n: int, confidence: float = _CONFIDENCE) -> tuple:
    """The exact central binomial interval of a rate from ``k`` of ``n``."""
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(_stats().beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(_stats().beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def random_part(perturbation: Perturbation) -> Perturbation:
    """The machine with its systematic parts known (removed): every injection's systematic values
    set to 0, its random parts kept."""
    inj = tuple(dataclasses.replace(i, systematic={k: np.zeros_like(np.asarray(v, float))
                                                   for k, v in i.systematic.items()})
                for i in perturbation.injections)
    return dataclasses.replace(perturbation, injections=inj)


def noise_model(geometry: Geometry, values: str, random_share: dict) -> InputModel:
    """The per-reading noise as an input model: Table 1 column ``values`` with each source scaled
    by the square root of its random share (the random parts' covariance)."""
    m = InputModel.from_table(geometry, values)
    for source in m.sources:
        m = m.scaled(source, math.sqrt(float(random_share.get(source, 0.0))))
    return m


def _bias(fault: Fault) -> np.ndarray:
    """The first-order bias (6,) m the fault puts on the readings (READINGS order)."""
    b = np.zeros(6)
    if fault.kind == "laser_bias":
        b[3 + fault.index] = fault.size
    elif fault.kind == "encoder_count":
        b[fault.index] = fault.size
    elif fault.kind == "backlash_jump":  # the carriage lags the encoder by half the added gap
        b[fault.index] = fault.size / 2
    return b


@dataclasses.dataclass(frozen=True, eq=False)
class FaultROC:
    """The ROC of the alarm per fault, size, machine kind and false-alarm rate (SI)."""

    values: str
    machines: int
    seed: int
    alphas: tuple
    covariance: dict  # "calibrated" / "uncalibrated" -> what the alarm's covariance is
    rows: list  # {fault, leg, size_m, calibrated, alpha, false_alarm_rate, power, intervals, predicted_power}
    chi2_fault_free: dict  # "calibrated" / "uncalibrated" -> (machines,) chi^2 of the fault-free machines

    def row(self, fault: str, size, calibrated: bool, alpha: float) -> dict:
        for r in self.rows:
            if (r["fault"] == fault and r["calibrated"] == calibrated and r["alpha"] == alpha
                    and (r["size_m"] == size or (r["size_m"] is None and size is None))):
                return r
        raise SimInputError(f"no ROC row for {fault!r}, size {size!r}, calibrated {calibrated}, alpha {alpha}")

    def to_dict(self) -> dict:
        return {"values": self.values, "machines": self.machines, "seed": self.seed, "alphas": list(self.alphas),
                "covariance": self.covariance, "confidence": _CONFIDENCE, "roc": self.rows}


def _chi2(geometry, qs, model, alpha):
    return fault_statistic(geometry, qs.encoders, lengths_from_lasers(geometry, qs.lasers), model,
                           alpha=alpha).chi2


def fault_roc(geometry: Geometry, *, values: str = "actual", machines: int = 200, seed: int = 0, points=None,
              faults=DEFAULT_FAULTS, alphas=DEFAULT_ALPHAS, calibrated=(False, True), legs=LEGS) -> FaultROC:
    """The alarm's ROC on the twin (module docstring). Machine k measures point k mod n (default
    the 30 measuring points) with its fault on leg ``legs[k mod len(legs)]``."""
    if machines < 10:
        raise SimInputError(f"machines must be >= 10, got {machines}")
    alphas = tuple(float(a) for a in alphas)
    if not all(0 < a < 1 for a in alphas):
        raise SimInputError(f"every alpha must lie in (0, 1), got {alphas}")
    tips = measuring_points(geometry) if points is None else np.asarray(points, float)
    motors = inverse(geometry, tips)
    seeds = task_seeds(seed, machines, 13)
    full = ReadingModel(InputModel.from_table(geometry, values))
    kinds = {False: "uncalibrated", True: "calibrated"}
    rows, chi2_free, covariance = [], {}, {}
    for cal in calibrated:
        chi2 = {None: np.empty(machines)}
        pred = {}
        model = None
        for k, (draw_seed, noise_seed) in enumerate(seeds):
            pert = Perturbation.draw(geometry, values, seed=draw_seed)
            if model is None:
                model = ReadingModel(noise_model(geometry, values, pert.random_share)) if cal else full
                covariance[kinds[cal]] = (
                    "the random parts' covariance (Table 1 scaled by the random shares: the per-reading noise)"
                    if cal else f"the readings' covariance of Table 1's {values} values, every source random")
            machine = random_part(pert) if cal else pert
            z = motors[k % len(motors)][None]
            leg = legs[k % len(legs)]
            state = NominalState.from_motors(geometry, z)
            qs = measure_with_fault(geometry, machine, None, z, seed=int(noise_seed))
            chi2[None][k] = _chi2(geometry, qs, model, alphas[0])[0]
            for kind, sizes in faults:
                for size in sizes:
                    f = Fault(kind, leg, size)
                    qf = measure_with_fault(geometry, machine, f, z, seed=int(noise_seed))
                    chi2.setdefault((kind, size), np.empty(machines))[k] = _chi2(geometry, qf, model, alphas[0])[0]
                    b = _bias(f)
                    p = (np.array([float(detection_power(state, model, b, alpha=a)[0]) for a in alphas])
                         if np.any(b) else np.full(len(alphas), np.nan))
                    pred.setdefault((kind, size), []).append(p)
        chi2_free[kinds[cal]] = chi2[None]
        for kind, sizes in faults:
            for size in sizes:
                c = chi2[(kind, size)]
                dof = 2 if kind == "laser_dropout" else 3
                predicted = np.mean(pred[(kind, size)], axis=0)
                for a_i, alpha in enumerate(alphas):
                    free = int(np.sum(chi2[None] > _stats().chi2.ppf(1 - alpha, 3)))
                    hit = int(np.sum(c > _stats().chi2.ppf(1 - alpha, dof)))
                    rows.append({"fault": kind, "size_m": size, "calibrated": cal, "alpha": alpha, "dof": dof,
                                 "false_alarm_rate": free / machines, "power": hit / machines,
                                 "false_alarm_interval": list(clopper_pearson(free, machines)),
                                 "power_interval": list(clopper_pearson(hit, machines)),
                                 "predicted_power": None if np.isnan(predicted[a_i]) else float(predicted[a_i])})
    return FaultROC(values=values, machines=machines, seed=seed, alphas=alphas, covariance=covariance, rows=rows,
                    chi2_fault_free=chi2_free)


@dataclasses.dataclass(frozen=True, eq=False)
class CalibratedAlarm:
    """The alarm on one machine calibrated on the twin, weighted by its calibration's covariance (SI).

    ``rows``: ``{fault, size_m, calibrated: "calibration", alpha, false_alarm_rate, power, ...}``
    over ``poses`` held-out configurations of each of ``machines`` machines (seeds ``seed`` ..
    ``seed + machines - 1``), pooled. One machine's calibration error is shared by its poses, so its
    rates are conditional on that calibration; over several machines, each with its own
    calibration and covariance, the pooled rates average over calibrations too, and each row also
    gives the per-machine rates (``false_alarm_rate_per_machine``, ``power_per_machine``); the
    pooled intervals (Clopper-Pearson) count the poses as independent, which within one machine
    they are not (they share its calibration): the per-machine rates show that spread.
    ``chi2_fault_free`` (machines * poses,).
    """

    values: str
    seed: int
    poses: int
    covariance: str
    rows: list
    chi2_fault_free: np.ndarray
    machines: int = 1

    def to_dict(self) -> dict:
        return {"values": self.values, "seed": self.seed, "poses": self.poses, "machines": self.machines,
                "covariance": self.covariance, "confidence": _CONFIDENCE, "roc": self.rows}


#: the reading faults judged on a calibrated machine (applied to its readings; a laser bias is
#: what the physics gives too, :func:`sim.faults.measure_with_fault`)
CALIBRATED_FAULTS = (("laser_bias", (20e-6, 50e-6, 100e-6)), ("laser_dropout", (None,)),
                     ("encoder_count", (50e-6, 100e-6, 200e-6)))


def calibrated_alarm(geometry: Geometry, *, values: str = "actual", seed: int = 0, poses: int = 400,
                     calibration_poses: int = 60, faults=CALIBRATED_FAULTS, alphas=DEFAULT_ALPHAS,
                     leg: str = "a", machines: int = 1) -> CalibratedAlarm:
    """The alarm of machines after their full calibration on the twin (:func:`sim.calibration.calibrate_machine`,
    with the bore offsets): the fused estimate with each machine's calibrated geometry and bore offsets,
    weighted by its ``C = G_theta Sigma G_theta^T + R`` (:class:`errors.calibration.CalibratedReadings`: its
    calibration's covariance Sigma and the sensors' noise R), on ``poses`` held-out configurations per
    machine with the sensors' noise, fault-free and with each reading fault on ``leg``. ``machines``
    K >= 1: seeds ``seed`` .. ``seed + K - 1`` (machine ``seed`` is the one machine of K = 1), pooled."""
    if poses < 10:
        raise SimInputError(f"poses must be >= 10, got {poses}")
    if int(machines) != machines or machines < 1:
        raise SimInputError(f"machines must be an integer >= 1, got {machines!r}")
    runs = [_calibrated_machine(geometry, values, seed + k, poses, calibration_poses, faults, leg)
            for k in range(int(machines))]
    free = np.concatenate([r[0] for r in runs])
    total = len(free)
    rows = []
    for j, (kind, size) in enumerate((kind, size) for kind, sizes in faults for size in sizes):
        for alpha in alphas:
            n_free = [int(np.sum(r[0] > _stats().chi2.ppf(1 - alpha, 3))) for r in runs]
            hits = [int(np.sum(r[1][j][0] > _stats().chi2.ppf(1 - alpha, r[1][j][1]))) for r in runs]
            row = {"fault": kind, "size_m": size, "calibrated": "calibration", "alpha": float(alpha),
                   "dof": int(max(np.max(r[1][j][1]) for r in runs)),
                   "false_alarm_rate": sum(n_free) / total, "power": sum(hits) / total,
                   "false_alarm_interval": list(clopper_pearson(sum(n_free), total)),
                   "power_interval": list(clopper_pearson(sum(hits), total))}
            if machines > 1:
                row["false_alarm_rate_per_machine"] = [v / poses for v in n_free]
                row["power_per_machine"] = [v / poses for v in hits]
            rows.append(row)
    text = ("the calibrated machine's readings' covariance: its calibration's covariance (21 parameters and the "
            "bore offsets) through the readings, plus the sensors' noise")
    if machines > 1:
        text += f" (each of the {machines} machines its own calibration and covariance)"
    return CalibratedAlarm(values=values, seed=seed, poses=poses, covariance=text, rows=rows, chi2_fault_free=free,
                           machines=int(machines))


def _calibrated_machine(geometry, values, seed, poses, calibration_poses, faults, leg):
    """One machine of :func:`calibrated_alarm`: its fault-free chi^2 (poses,) and per fault and size
    (in ``faults`` order) the faulty readings' (chi^2 (poses,), dof (poses,))."""
    from errors.calibration import calibrated_readings

    from ..calibration import SimMachine, calibrate_machine, held_out_poses
    from ..faults import apply_to_readings

    rng = np.random.default_rng(seed)
    machine = SimMachine.draw(geometry, values, rng)
    rep = calibrate_machine(machine, poses=calibration_poses, repeats=10, held_out=20, rng=rng)
    cr = calibrated_readings(rep.full, noise=np.maximum(np.r_[np.full(3, machine.sigma_encoder),
                                                              np.full(3, machine.sigma_laser)], 1e-9))
    r = machine.run(held_out_poses(geometry, poses, rng), noise=True)
    free = cr.estimate(r.encoders, r.lasers).chi2
    out = []
    for kind, sizes in faults:
        for size in sizes:
            enc, las = r.encoders.copy(), r.lasers.copy()
            f = Fault(kind, leg, size)
            if kind == "laser_bias":
                las[:, f.index] += size
            else:
                enc, las = apply_to_readings(f, enc, las)
            est = cr.estimate(enc, las)
            out.append((est.chi2, est.dof))
    return free, out
