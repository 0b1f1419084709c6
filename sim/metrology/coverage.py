"""Validation of the task uncertainty with known truth, as ISO/TS 15530-4 asks: the E_n coverage.

Over ``machines`` virtual machines drawn from Table 1 column ``values``
(:meth:`sim.perturb.Perturbation.draw`, each with its own seeds, spawned from the run's), every task of
:func:`validation_tasks` is measured on the twin (:mod:`sim.probing`), whose artefacts are
exact, so the true value is known, in two states:

* ``nominal``: uncalibrated, measured with the nominal geometry; U from the Table 1 knowledge
  (:meth:`errors.metrology.MachineKnowledge.from_table`), the same for every machine, one
  virtual-CMM run per task (``nominal_trials``, or the S1 adaptive stop);
* ``calibrated``: each machine first calibrated on the twin (the MuJoCo machine,
  :func:`sim.calibration.full_calibration`: ``poses`` D-optimal poses, each approached upward,
  ``repeats`` readings each, the master CMM), then measured with its calibrated geometry; U
  from its own calibration's covariance (``trials`` fixed trials per machine and task), the
  backlash lag relative to the calibration's side (``backlash_reference`` +1).

Both knowledges hold the twin's backlash as it is (:mod:`errors.metrology.knowledge`): a lag
h >= 0 per motor and machine along each motor's motion, its mean corrected (the estimate is the
measured value less the virtual CMM's mean error), its spread in U.

``E_n = (estimate - true) / U``; :func:`errors.metrology.coverage_check` asks that the fraction
with |E_n| <= 1 lie in the 99 % interval of the count the statements claim: each U's own
probability of holding the true value (its Monte Carlo's fraction within U,
:attr:`errors.metrology.TaskUncertainty.coverage_probability`; 0.9545 for a normal output,
not 0.95: :mod:`errors.metrology.coverage` says why). :meth:`EnCoverage.rescaled` repeats the
check with every U scaled and the claims kept (U / 2 must fail).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from errors.metrology import (STATES, MachineKnowledge, backlash_sigmas, coverage_check, distance_task, plane_task,
                              sphere_task, task_uncertainty)
from kinematics import Geometry, home_pose

from ..calibration import SimMachine, full_calibration
from ..exceptions import SimError, SimInputError
from ..executor import gather, task_seeds
from ..perturb import Perturbation
from ..probing import Prober
from ..seeding import independent_seeds

__all__ = ["validation_tasks", "EnCoverage", "en_coverage", "coverage_task", "reduced_en_coverage",
           "DEFAULT_TRIALS", "REDUCED_TRIALS", "REDUCED_NOMINAL_TRIALS", "REDUCED_MACHINES", "REDUCED_STATES"]

DEFAULT_TRIALS = 4000
#: every calibration pose approached upward (unidirectional positioning: the backlash lag a constant
#: the pivots absorb; errors.metrology.knowledge says why)
CALIBRATION_APPROACH = 1
#: the reduced check's Monte Carlo trials: per calibrated machine and task, per uncalibrated task
REDUCED_TRIALS, REDUCED_NOMINAL_TRIALS = 2000, 20_000
#: the reduced check's machines and states (:func:`reduced_en_coverage`)
REDUCED_MACHINES, REDUCED_STATES = 20, ("nominal",)


def validation_tasks(g: Geometry) -> tuple:
    """The three tasks of the validation, about the design cube's centre c (the home tip):
    the reference sphere at c + (20, -15, -20) mm (25 points), the distance from
    c + (-35, -30, -25) mm to c + (35, 30, 25) mm (104.9 mm, near a space diagonal) on a gauge
    block, and a horizontal flat at c + (-20, 25, -35) mm (9 points)."""
    if g.artefacts is None or g.probe is None:
        raise SimError("the machine file needs [probe] and [artefacts] sections")
    c = home_pose(g).tip
    a = g.artefacts
    mm = lambda *v: c + np.array(v) * 1e-3  # noqa: E731
    return (sphere_task(mm(20, -15, -20), a.sphere_diameter, 25, name="val_sphere"),
            distance_task(mm(-35, -30, -25), mm(35, 30, 25), a.gauge_block[1], a.gauge_block[2], name="val_gauge"),
            plane_task(mm(-20, 25, -35), (0.0, 0.0, 1.0), 9, name="val_flat"))


@dataclasses.dataclass(frozen=True, eq=False)
class EnCoverage:
    """The coverage check's data and verdicts (SI): per (task, state) the estimates, true values,
    expanded uncertainties and the probabilities their statements claim, over the machines
    (``values``: {(task, state): (est, true, U, claimed)}), the ``checks``
    (errors.metrology.CoverageCheck), ``settings`` and ``wall_seconds``."""

    values: dict
    checks: tuple
    settings: dict
    wall_seconds: float
    scale: float = 1.0

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def rescaled(self, factor: float) -> "EnCoverage":
        """The same measurements checked with every U multiplied by ``factor`` (the statements' claimed
        probabilities kept: a U scaled by mistake still claims them)."""
        checks = tuple(coverage_check(t, s, est, true, factor * u, p=claimed)
                       for (t, s), (est, true, u, claimed) in self.values.items())
        return dataclasses.replace(self, checks=checks, scale=self.scale * factor)

    def to_dict(self) -> dict:
        return {"en_coverage": [c.to_dict() for c in self.checks], "passed": self.passed,
                "uncertainty_scale": self.scale, "settings": self.settings, "wall_seconds": self.wall_seconds,
                "median_U_m": {f"{t}/{s}": float(np.median(v[2])) for (t, s), v in self.values.items()}}


def en_coverage(nominal: Geometry, *, machines: int = 200, values: str = "actual", seed: int = 0, states=STATES,
                tasks=None, trials: int = DEFAULT_TRIALS, nominal_trials: int | None = None, poses: int = 60,
                repeats: int = 10, uncertainty_scale: float = 1.0, executor=None, progress=None,
                wait: bool = True):
    """The E_n coverage check (module docstring): an :class:`EnCoverage`. Each machine is one task
    (:func:`coverage_task`) with its own seeds, spawned from ``seed``
    (:func:`sim.executor.task_seeds`), so the result does not depend on where the tasks run:
    here (``executor`` None) or on ``executor``'s workers (:func:`sim.executor`), every machine
    submitted before the uncalibrated U are computed here. ``progress(done, total)`` after each
    machine. ``wait=False`` (with an executor): the machines submitted, returns an object whose
    ``result()`` computes the uncalibrated U here and gathers them."""
    t0 = time.perf_counter()
    if not (isinstance(machines, (int, np.integer)) and machines >= 1):
        raise SimInputError(f"machines must be an integer >= 1, got {machines!r}")
    unknown = [s for s in states if s not in STATES]
    if unknown or not states:
        raise SimInputError(f"unknown states {unknown or list(states)}; expected some of {STATES}")
    tasks = validation_tasks(nominal) if tasks is None else tuple(tasks)
    job = _Job(nominal, values, tuple(states), tasks, trials, poses, repeats)
    pairs = task_seeds(seed, machines, 1553)
    futures = None if executor is None else [executor.submit(coverage_task, pair, job) for pair in pairs]
    settings = {"machines": machines, "values": values, "seed": seed, "states": list(states),
                "tasks": [task.to_dict() for task in tasks], "trials_calibrated": trials,
                "trials_nominal": nominal_trials, "calibration_poses": poses, "calibration_repeats": repeats,
                "calibration": "full 21-parameter calibration on the MuJoCo twin (sim.calibration.full_calibration, "
                "the master CMM), every pose approached upward",
                "seeds": "per machine, spawned from the seed (sim.executor.task_seeds(seed, machines, 1553))",
                "executor": "this process" if executor is None else executor.describe()}
    pending = _Pending(job, pairs, futures, seed, nominal_trials, uncertainty_scale, settings, progress, t0)
    return pending.result() if wait or executor is None else pending


@dataclasses.dataclass(eq=False)
class _Pending:
    """An :func:`en_coverage` whose machines may still run: ``result()`` finishes it here."""

    job: "_Job"
    pairs: list
    futures: list | None
    seed: int
    nominal_trials: int | None
    scale: float
    settings: dict
    progress: object
    t0: float

    def result(self) -> EnCoverage:
        job, tasks, g = self.job, self.job.tasks, self.job.nominal
        u_nominal = {}
        if "nominal" in job.states:  # one virtual-CMM run per task: the same knowledge for every machine
            prior = MachineKnowledge.from_table(g, job.values)
            rng = np.random.default_rng(independent_seeds(self.seed, 1, 1553)[0])
            for task in tasks:
                u_nominal[task.kind] = task_uncertainty(task, prior, g.probe, rng, trials=self.nominal_trials)
        if self.futures is not None:
            results = gather(self.futures, self.progress)
        else:
            results = []
            for k, pair in enumerate(self.pairs):
                results.append(coverage_task(pair, job))
                if self.progress is not None:
                    self.progress(k + 1, len(self.pairs))
        true = {task.kind: task.true_value for task in tasks}
        rows = {(task.kind, s): ([], [], [], []) for task in tasks for s in job.states}
        for out in results:
            for (kind, state), (value, mean_error, big_u, claimed) in out.items():
                if state == "nominal":
                    nominal = u_nominal[kind]
                    mean_error, big_u, claimed = nominal.mean_error, nominal.U, nominal.coverage_probability
                for col, v in zip(rows[(kind, state)], (value - mean_error, true[kind], big_u, claimed)):
                    col.append(v)
        data = {key: tuple(np.array(v) for v in cols) for key, cols in rows.items()}
        settings = {**self.settings, "trials_nominal": {k: v.trials for k, v in u_nominal.items()},
                    "nominal_converged": {k: v.converged for k, v in u_nominal.items()}}
        out = EnCoverage(values=data, checks=(), settings=settings, wall_seconds=0.0).rescaled(self.scale)
        return dataclasses.replace(out, wall_seconds=time.perf_counter() - self.t0)


@dataclasses.dataclass(frozen=True, eq=False)
class _Job:
    """What every machine of :func:`en_coverage` shares (picklable: sent with each task)."""

    nominal: Geometry
    values: str
    states: tuple
    tasks: tuple
    trials: int
    poses: int
    repeats: int


def coverage_task(seeds: tuple, job: _Job) -> dict:
    """One machine of :func:`en_coverage` (a task for :func:`sim.executor`): drawn with
    ``seeds[0]``, its noise, calibration and Monte Carlo from ``seeds[1]``; returns
    ``{(task kind, state): (measured value, mean error, U, the probability U claims)}`` (the
    uncalibrated state's mean error, U and claim are the caller's, shared by every machine: NaN
    here)."""
    g = job.nominal
    t = g.error_table(job.values)
    u = t.standard_uncertainty  # the one epsilon -> sigma rule
    shapes = [s for task in job.tasks for s in task.shapes]
    draw_seed, rest = seeds
    noise_seed, cal_seed, mc_seed = independent_seeds(rest, 3, 1553)
    pert = Perturbation.draw(g, job.values, seed=draw_seed)
    out = {}
    for si, state in enumerate(job.states):
        if state == "nominal":
            measuring = g
        else:
            machine = SimMachine(g, pert, seed=cal_seed)
            cal, _ = full_calibration(machine, poses=job.poses, repeats=job.repeats,
                                      rng=np.random.default_rng(cal_seed), approach=CALIBRATION_APPROACH)
            measuring = cal.geometry
            know = MachineKnowledge.from_calibration(measuring, cal.covariance, sigma_laser=machine.sigma_laser,
                                                     sigma_pretravel=u(t.ep), backlash_reference=CALIBRATION_APPROACH,
                                                     **backlash_sigmas(u(t.em), pert.random_share["em"]))
            rng = np.random.default_rng(independent_seeds(mc_seed, 1, si)[0])
        prober = Prober(g, shapes, perturbation=pert, measuring=measuring, pretravel_sigma=u(t.ep),
                        pretravel_distribution=t.distribution, seed=independent_seeds(noise_seed, 1, si)[0])
        measured = prober.run_plans([task.plan for task in job.tasks])  # as task by task, batched together
        for task, touches in zip(job.tasks, measured):
            value = float(task.value(np.array([t.centre for t in touches]), prober.probe))
            if state == "nominal":
                out[(task.kind, state)] = (value, np.nan, np.nan, np.nan)
            else:
                unc = task_uncertainty(task, know, g.probe, rng, trials=job.trials)
                out[(task.kind, state)] = (value, unc.mean_error, unc.U, unc.coverage_probability)
    return out


def reduced_en_coverage(geometry: Geometry, *, machines: int = REDUCED_MACHINES, seed: int = 0,
                        values: str = "actual", states=REDUCED_STATES, nominal_trials: int = REDUCED_NOMINAL_TRIALS,
                        trials: int = REDUCED_TRIALS, executor=None, progress=None, wait: bool = True):
    """The reduced check of ``tetracmm validate``: :func:`en_coverage` over ``machines`` machines
    (default :data:`REDUCED_MACHINES`, the three tasks) in ``states`` (default the uncalibrated
    state only: a calibrated machine costs a calibration on the twin, about 1 s, against 0.03 s
    for its 36 touches), with fixed Monte Carlo runs (``nominal_trials`` per task for the
    shared uncalibrated U, ``trials`` per calibrated machine and task). With 20 machines the
    99 % interval is [0.80, 1.00] for a claim of 0.95 or 0.9545: a task with the right U passes
    with probability 0.997-0.998, one with its uncertainty halved (coverage about 0.68) with
    probability 0.19; it does
    not see a 20 % error: the full check is
    ``tetracmm uncertainty --validate --machines 200``. ``executor``, ``progress`` and ``wait``
    as :func:`en_coverage`'s."""
    return en_coverage(geometry, machines=machines, values=values, seed=seed, states=tuple(states), trials=trials,
                       nominal_trials=nominal_trials, executor=executor, progress=progress, wait=wait)

