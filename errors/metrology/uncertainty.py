"""Task-specific uncertainty by simulation, in the manner of a virtual CMM (ISO/TS 15530-4).

Each trial draws one machine from a :class:`~.knowledge.MachineKnowledge` (its systematic state
once, the readings' random parts and the pre-travel per touch), lets it record the task's
touches (:meth:`~.knowledge.MachineKnowledge.point_errors`), and re-evaluates the task from
those points (fits the feature; :meth:`~.tasks.Task.value`). The output quantity is the task's
error E = value - true value. From the trials (GUM S1): the mean error, the standard
uncertainty u = s(E), U = 2 u (k = 2) and the probabilistically symmetric 95 % coverage
interval of the measurand, ``[y_meas - e_hi, y_meas - e_lo]`` with e_lo, e_hi the 2.5 % and
97.5 % quantiles of E (S1 §7.7); the estimate is the measured value less the mean error.

What U claims: ``coverage_probability``, the fraction of the trials' errors within U of their
mean, the probability that the interval estimate +- U holds the true value under the
distribution the virtual CMM computed. A k = 2 statement is not a 95 % one: for a normal
output it is P(|z| <= 2) = 0.9545, and for a sum of a few uniform effects more. The E_n check
(:mod:`.coverage`) tests the fraction of machines within +-U against this probability.

Stopping: a fixed number of trials, or the adaptive procedure of S1 §7.9 (as
:func:`errors.montecarlo.adaptive_monte_carlo`, for one scalar): blocks of ``block`` trials;
after each block h >= 2 the standard deviations of the h block values of the mean, u, e_lo and
e_hi, divided by sqrt(h), must each be at most half the numerical tolerance of u for
``n_dig`` significant digits. Results use all trials for the mean and u and the block means
for the interval ends (S1 §7.9.4).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinematics import ProbeSpec

from ..exceptions import InputError
from ..montecarlo import numerical_tolerance
from .knowledge import MachineKnowledge
from .tasks import Task

__all__ = ["TaskUncertainty", "task_uncertainty", "task_errors", "touch_motion", "BLOCK"]

BLOCK = 10_000


@dataclasses.dataclass(frozen=True)
class TaskUncertainty:
    """The virtual CMM's statement for one task (SI).

    value : the estimate (measured value less the mean error; the task's nominal value if nothing
    was measured) · measured : the measured value or None · mean_error, u, U (k = 2) ·
    interval : (2,) the 95 % coverage interval · error_quantiles : (2,) e_lo, e_hi · trials,
    blocks, converged (the adaptive rule met; True for a fixed run), n_dig · coverage_probability :
    the fraction of the trials' errors within U of the mean error (module docstring).
    """

    task: str
    state: str
    value: float
    measured: float | None
    true_value: float
    mean_error: float
    u: float
    U: float
    interval: tuple
    error_quantiles: tuple
    trials: int
    blocks: int
    converged: bool
    n_dig: int
    coverage_probability: float

    def to_dict(self) -> dict:
        """JSON (SI): ``task``, ``value_m``, ``u_m``, ``U_k2_m``, ``interval_m``, ``trials`` and the rest."""
        return {"task": self.task, "state": self.state, "value_m": self.value, "measured_m": self.measured,
                "true_value_m": self.true_value, "mean_error_m": self.mean_error, "u_m": self.u,
                "U_k2_m": self.U, "interval_m": list(self.interval),
                "error_quantiles_m": list(self.error_quantiles), "trials": self.trials, "blocks": self.blocks,
                "converged": self.converged, "n_dig": self.n_dig,
                "coverage_probability_of_U": self.coverage_probability}


def task_errors(task: Task, knowledge: MachineKnowledge, probe: ProbeSpec, rng: np.random.Generator,
                trials: int, readings=None, motion=None) -> np.ndarray:
    """E = value - true value of ``trials`` simulated measurements of ``task`` (trials,) m; the motors'
    directions of motion (``motion``, default :func:`touch_motion`) give the backlash lag's signs."""
    centres = task.plan.recorded_centres(probe)
    if motion is None:
        motion = touch_motion(task, knowledge, probe)
    err = knowledge.point_errors(centres, task.plan.approach, rng, trials, readings=readings, motion=motion)
    return task.value(centres + err, probe) - task.true_value


def touch_motion(task: Task, knowledge: MachineKnowledge, probe: ProbeSpec) -> np.ndarray:
    """The motors' directions of motion (n, 3) at the task's touches: from each probing move's start
    to its recorded centre (:meth:`~.knowledge.MachineKnowledge.motor_motion`)."""
    return knowledge.motor_motion(task.plan.start_centres(probe), task.plan.recorded_centres(probe))


def _within(e, mean: float, big_u: float) -> int:
    """How many errors lie within ``big_u`` of ``mean``."""
    return int(np.count_nonzero(np.abs(e - mean) <= big_u))


def _stats(e, p):
    q = np.quantile(e, [(1 - p) / 2, (1 + p) / 2])
    return float(np.mean(e)), float(np.std(e, ddof=1)), float(q[0]), float(q[1])


def task_uncertainty(task: Task, knowledge: MachineKnowledge, probe: ProbeSpec, rng: np.random.Generator, *,
                     measured: float | None = None, trials: int | None = None, block: int = BLOCK,
                     n_dig: int = 2, max_trials: int = 1_000_000, p: float = 0.95,
                     progress=None) -> TaskUncertainty:
    """The task's uncertainty from ``knowledge`` (module docstring): ``trials`` fixed, or adaptive
    (``trials`` None) in blocks of ``block`` up to ``max_trials``; ``progress(done, total)``."""
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if trials is not None and not (isinstance(trials, (int, np.integer)) and trials >= 2):
        raise InputError(f"trials must be an integer >= 2, got {trials!r}")
    if not (isinstance(block, (int, np.integer)) and block >= 2):
        raise InputError(f"block must be an integer >= 2, got {block!r}")
    if trials is None and not max_trials >= 2 * block:
        raise InputError(f"max_trials must be at least two blocks ({2 * block}), got {max_trials}")
    readings = knowledge.readings(task.plan.recorded_centres(probe))
    motion = touch_motion(task, knowledge, probe)
    if trials is not None:
        e = task_errors(task, knowledge, probe, rng, int(trials), readings, motion)
        mean, u, lo, hi = _stats(e, p)
        h, converged, total = 1, True, int(trials)
        blocks = [e]
    else:
        sums, hist, total, h, converged, blocks = np.zeros(2), [], 0, 0, False, []
        max_blocks = int(max_trials) // int(block)
        while h < max_blocks:
            e = task_errors(task, knowledge, probe, rng, int(block), readings, motion)
            hist.append(_stats(e, p))
            blocks.append(e)
            sums += [np.sum(e), np.sum(e * e)]
            total += len(e)
            h += 1
            if progress is not None:
                progress(h, max_blocks)
            if h < 2:
                continue
            spread = np.std(np.array(hist), axis=0, ddof=1) / math.sqrt(h)
            u_all = math.sqrt(max((sums[1] - sums[0] ** 2 / total) / (total - 1), 0.0))
            if np.all(2 * spread <= numerical_tolerance(u_all, n_dig)):
                converged = True
                break
        mean = sums[0] / total
        u = math.sqrt(max((sums[1] - sums[0] ** 2 / total) / (total - 1), 0.0))
        lo, hi = (float(v) for v in np.mean(np.array(hist), axis=0)[2:])
    within = sum(_within(e, mean, 2.0 * u) for e in blocks)
    y_meas = task.true_value + mean if measured is None else float(measured)
    return TaskUncertainty(task=task.kind, state=knowledge.state, value=float(y_meas - mean),
                           measured=None if measured is None else float(measured), true_value=task.true_value,
                           mean_error=float(mean), u=float(u), U=2.0 * float(u),
                           interval=(float(y_meas - hi), float(y_meas - lo)), error_quantiles=(float(lo), float(hi)),
                           trials=int(total), blocks=int(h), converged=bool(converged), n_dig=int(n_dig),
                           coverage_probability=within / int(total))
