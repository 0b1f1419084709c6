"""``tetracmm validate``: every check of :mod:`sim.validation`, one result.

:func:`run_validation` runs the nominal agreement and the column check (every measuring mode),
the ensembles (actual, then design values; each of ``modes``), the thermal terms against the
twin's expansion, the 30-point experiment (each of ``modes``) and the elastic frame's checks
(:mod:`.elastic`) (:func:`~.log.write_validation_rrd` logs them to one ``.rrd``). Numbers only:
the report and the figures are made by the command line (``scripts/cmd_validate.py``).

The geometric checks (nominal, columns, ensembles, 30 points) run on the rigid frame (the legs
welded to the hub, ``VirtualMachine``'s default): they judge the paper's geometric model, which
leaves the frame's deflection out, and the elastic twin's sag reaches the paper mode's estimate
at first order (tens of um before compensation) and the encoder mode's at second order (about
1 nm, the nominal agreement's limit). The elastic checks run the physical machine, the elastic
frame, and judge the closed form and the compensation against it; with ``sources="all"`` the
ensembles on the elastic-thermal twin (the elastic frame with every source, its tubes drawn,
:func:`~.ensemble.ensemble_check` with ``frame="elastic"``) judge the AM with the elastic terms.

``checks`` are the verdicts on the project's model, each against its stated limit.
``findings`` are other models judged by the same rules on the same machines (the paper's
mapping of eb, :data:`FINDING_VARIANTS`): shown beside the checks, never counted in ``passed``.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from errors import SOURCE_SETS, InputModel, NominalState, cramer_rao
from kinematics import Geometry, inverse, measuring_points

from .. import SimInputError
from ..metrology import EnCoverage, reduced_en_coverage
from .columns import ColumnCheck, column_check
from .elastic import ElasticCheck, elastic_check
from .ensemble import EnsembleCheck, ensemble_check, ensemble_errors
from .nominal import NominalAgreement, nominal_agreement
from .points30 import Points30, points30_experiment
from .thermal import ThermalCheck, thermal_check

__all__ = ["Validation", "run_validation", "DEFAULT_MACHINES", "FINDING_VARIANTS", "ELASTIC_MACHINES",
           "elastic_ensemble_modes"]

DEFAULT_MACHINES = 500
#: machines of each elastic-thermal ensemble (``validate --sources all``; ``--elastic-machines`` for
#: another number, e.g. the full 500): an equilibrium with every source costs about 4 loop closures
#: (a machine at the 30 points, three modes: 63 ms against the rigid twin's 15 ms, measured), and
#: at 200 machines a simultaneous 99 % interval is +-19 % wide (500: +-12 %), narrow enough for a
#: compliance model a factor 3 off, not for the elastic terms left out (their share is <= 16 %
#: of a variance, a ratio <= 1.09)
ELASTIC_MACHINES = 200


def elastic_ensemble_modes(modes) -> tuple:
    """The modes of the elastic-thermal ensembles: ``modes``, and the mechanism mode if none of them
    is compensated (the elastic terms reach only the compensated modes)."""
    from errors import COMPENSATED_MODES

    modes = tuple(dict.fromkeys(modes))
    return modes if any(m in COMPENSATED_MODES for m in modes) else modes + ("mechanism",)
#: label -> Table 1 mapping of the input models judged beside the project's in each ensemble
FINDING_VARIANTS = {"the paper's mapping of eb": "paper"}


@dataclasses.dataclass(frozen=True, eq=False)
class Validation:
    """All checks of one validation run (SI)."""

    settings: dict
    nominal: NominalAgreement
    columns: ColumnCheck
    ensembles: tuple  # EnsembleCheck per Table 1 column (actual, design) and mode
    points30: Points30  # the first mode's (Figs 12, 13)
    thermal: ThermalCheck
    wall_seconds: float
    elastic: ElasticCheck | None = None
    points30_modes: tuple = ()  # Points30 of every mode (the first is ``points30``)
    bound_sigma: dict = dataclasses.field(default_factory=dict)  # values -> (n, 3) m the Cramer-Rao bound

    en_coverage: object = None  # sim.metrology.EnCoverage: the reduced E_n check (None: not run)
    elastic_ensembles: tuple = ()  # EnsembleCheck on the elastic-thermal twin (sources="all") per column and mode

    @property
    def comparison(self) -> list:
        """The modes side by side (issue 13): per Table 1 column and mode, the twin's sigma
        (x, y, z, mean over the points) and volumetric 3 sigma (mean and max over the points)
        across the ensemble's machines, the AM's, and the Cramer-Rao bound of the six readings
        under the same input model (the points each mode is judged at)."""
        out = []
        for e in self.ensembles:
            use = np.ones(len(e.sim_sigma), bool) if e.model.judged is None else e.model.judged
            sim, am = e.sim_sigma[use], e.am_sigma[use]
            row = {"values": e.values, "mode": e.mode, "machines": e.machines, "points": int(use.sum()),
                   "sim_sigma_m": sim.mean(axis=0).tolist(), "am_sigma_m": am.mean(axis=0).tolist(),
                   "sim_volumetric_3sigma_m": float(np.mean(3 * np.linalg.norm(sim, axis=-1))),
                   "sim_volumetric_3sigma_max_m": float(np.max(3 * np.linalg.norm(sim, axis=-1))),
                   "am_volumetric_3sigma_m": float(np.mean(3 * np.linalg.norm(am, axis=-1)))}
            crb = self.bound_sigma.get(e.values)
            if crb is not None:
                row["crb_sigma_m"] = crb[use].mean(axis=0).tolist()
                row["crb_volumetric_3sigma_m"] = float(np.mean(3 * np.linalg.norm(crb[use], axis=-1)))
            out.append(row)
        return out

    @property
    def modes(self) -> tuple:
        """The modes of the ensembles and the 30-point experiments, in order."""
        return tuple(dict.fromkeys(e.mode for e in self.ensembles)) or (self.points30.mode,)

    @property
    def checks(self) -> dict:
        """check name -> passed (the project's model against each check's stated limit)."""
        out = {"nominal agreement": self.nominal.passed, "Jacobian column by column": self.columns.passed}
        for e in self.ensembles:
            out[f"ensemble, {e.values} values" + _all(e) + ("" if e.mode == "encoder" else f", {e.mode} mode")] = e.passed
        for e in self.elastic_ensembles:
            out[f"ensemble, {e.values} values, all sources, elastic-thermal twin, {e.mode} mode"] = e.passed
        for p in self.points30_modes or (self.points30,):
            out[f"30-point experiment, {p.values} values" + ("" if p.mode == "encoder" else f", {p.mode} mode")] = p.passed
        if self.elastic is not None:
            out["elastic frame: twin vs closed-form compliance"] = self.elastic.compliance_passed
            out["elastic frame: static equilibrium"] = self.elastic.equilibrium_passed
            out["elastic frame: sag and probing-force compensation"] = self.elastic.compensation_passed
            if self.elastic.columns is not None:
                out["elastic frame: the elastic terms' columns"] = self.elastic.columns.passed
        out["thermal terms vs the twin's expansion"] = self.thermal.passed
        if self.en_coverage is not None:
            out[f"E_n coverage, {self.en_coverage.settings['values']} values"] = self.en_coverage.passed
        return out

    @property
    def findings(self) -> dict:
        """finding name -> {passed, verdict, sigma_sim/sigma_AM range, diagnosis}: the other input
        models of the ensembles, judged by the same rule (not counted in ``passed``)."""
        out = {}
        for e in self.ensembles:
            for label, a in e.variants.items():
                verdict = "passes" if a.contains_one else f"fails: {label}" if a.diagnosis == "eb" else (
                    f"fails (diagnosis: {a.diagnosis})" if a.diagnosis else "fails (no single source explains it)")
                out[f"ensemble, {e.values} values{_all(e)}, {label}"] = {
                    "passed": a.contains_one, "verdict": verdict, "mapping": a.mapping,
                    "ratio_sim_over_am_range": list(a.ratio_range),
                    "model_ratio_sim_over_am_range": list(e.model.ratio_range),
                    "diagnosis": a.diagnosis, "am_change": a.am_change}
        return out

    @property
    def passed(self) -> bool:
        return all(self.checks.values())

    def to_dict(self) -> dict:
        """JSON-ready: ``passed``, ``nominal_max_error_m``, ``columns``, ``ensemble``, ``points30``, ..."""
        ens = {e.values: e for e in self.ensembles if e.mode == "encoder"}

        def per_point(e: EnsembleCheck):
            return [{"point": i + 1, "judged": bool(e.model.judged is None or e.model.judged[i]),
                     "ratio_sim_over_am": e.ratio_sim_over_am[i].tolist(),
                     "ci99": e.ci[i].tolist(), "ci99_simultaneous": e.ci_simultaneous[i].tolist(),
                     "ratio_sim_over_mc": e.ratio_sim_over_mc[i].tolist(),
                     "sim_sigma_m": e.sim_sigma[i].tolist(), "am_sigma_m": e.am_sigma[i].tolist(),
                     "mc_sigma_m": e.mc_sigma[i].tolist(),
                     "variants": {k: {"ratio_sim_over_am": a.ratio_sim_over_am[i].tolist(),
                                      "am_sigma_m": a.am_sigma[i].tolist()} for k, a in e.variants.items()}}
                    for i in range(len(e.ratio_sim_over_am))]

        def points30(p: Points30):
            return [{"point": i + 1, "tip": p.tips[i].tolist(),
                     "error_vs_master_m": float(p.error_vs_master[i]),
                     "error_vs_truth_m": float(p.error_vs_truth[i]),
                     "am_3sigma_m": float(p.am_3sigma[i]), "mc_3sigma_m": float(p.mc_3sigma[i])}
                    for i in range(len(p.tips))]

        def points30_check(p: Points30):
            return {"chi2": p.chi2, "dof": p.chi2_dof, "normalised_chi2": p.chi2 / p.chi2_dof,
                    "interval": p.chi2_interval.tolist(), "confidence": p.confidence, "passed": p.passed}

        def summary(e: EnsembleCheck):
            return {"values": e.values, "sources": e.sources, "mode": e.mode, "machines": e.machines, "seed": e.seed,
                    "confidence": e.confidence, "mapping": e.model.mapping,
                    "contains_one": e.contains_one, "passed": e.passed,
                    "ratio_sim_over_am_range": list(e.model.ratio_range),
                    "points_judged": (np.flatnonzero(e.model.judged) + 1).tolist() if e.model.judged is not None
                    else list(range(1, len(e.sim_sigma) + 1)),
                    "diagnosis": e.model.diagnosis, "am_change": e.model.am_change,
                    "variants": {k: {"mapping": a.mapping, "contains_one": a.contains_one,
                                     "ratio_sim_over_am_range": list(a.ratio_range),
                                     "diagnosis": a.diagnosis, "am_change": a.am_change}
                                 for k, a in e.variants.items()}}

        p = self.points30
        return {
            "passed": self.passed,
            "checks": self.checks,
            "findings": self.findings,
            "settings": self.settings,
            "wall_seconds": self.wall_seconds,
            "nominal_max_error_m": max(self.nominal.quasi_static_max.values()),
            "nominal": self.nominal.to_dict(),
            "columns": dict(self.columns.worst["encoder"]),
            "columns_paper": dict(self.columns.worst.get("paper", {})),
            "column_check": self.columns.to_dict(),
            "ensemble": per_point(ens["actual"]) if "actual" in ens else [],
            "ensemble_design": per_point(ens["design"]) if "design" in ens else [],
            "ensemble_summary": {t: summary(e) for t, e in ens.items()},
            "ensembles_by_mode": {mode: {e.values: {"summary": summary(e), "points": per_point(e)}
                                         for e in self.ensembles if e.mode == mode} for mode in self.modes},
            "elastic_ensembles": [{"summary": {**summary(e), "frame": e.frame}, "points": per_point(e)}
                                  for e in self.elastic_ensembles],
            "points30": points30(p),
            "points30_mode": p.mode,
            "points30_outside_budget": p.outside,
            "points30_check": points30_check(p),
            "points30_perturbation": p.perturbation,
            "elastic": self.elastic.to_dict() if self.elastic is not None else None,
            "thermal": self.thermal.to_dict(),
            "mode_comparison": self.comparison,
            "points30_by_mode": {q.mode: {"points": points30(q), "check": points30_check(q), "outside_budget": q.outside}
                                 for q in (self.points30_modes or (p,))},
            "en_coverage": [] if self.en_coverage is None else self.en_coverage.to_dict()["en_coverage"],
            "en_coverage_summary": None if self.en_coverage is None else {
                k: v for k, v in self.en_coverage.to_dict().items() if k != "en_coverage"},
        }


def _all(e: EnsembleCheck) -> str:
    """The ensemble's name's note of its sources (none for Table 1's)."""
    return "" if e.sources == "table" else ", all sources"


def _nominal_task(geometry: Geometry, configurations: int, seed: int) -> NominalAgreement:
    """The nominal agreement as a task: its machine is left out of the result (the caller
    rebuilds the nominal machine, which pickles slowly)."""
    return dataclasses.replace(nominal_agreement(geometry, configurations=configurations, seed=seed), machine=None)


def _here(geometry, tips, values, sources):
    """The checks with no task of their own: the thermal terms and the Cramer-Rao bound per column."""
    state = NominalState.from_tips(geometry, tips)
    bounds = {t: cramer_rao(state, InputModel.from_table(geometry, t, sources=sources)).sigma for t in values}
    return thermal_check(geometry, tips), bounds


def run_validation(geometry: Geometry, *, machines: int = DEFAULT_MACHINES, seed: int = 0, points=None,
                   configurations: int = 200, mc_trials: int = 10_000, values=("actual", "design"),
                   modes=("encoder",), executor=None, progress=None, points30=None,
                   en_machines: int = 20, sources: str = "table", elastic_machines: int = ELASTIC_MACHINES,
                   on_nominal=None) -> Validation:
    """Run every check. ``points``: the measuring points (default the 30 of
    :func:`kinematics.measuring_points`); ``modes``: the measuring modes of the ensembles and
    the 30-point experiments (the first one's is ``points30``, Figs 12 and 13; the nominal
    agreement and the column check judge every mode); ``progress(stage, done, total)`` reports
    each stage; ``executor`` (:func:`sim.executor`) runs the independent tasks (the nominal
    agreement, the 30-point experiments, the ensembles' machines, the column injections), all
    submitted at once, on its workers while this process computes the ensembles' AM and MC;
    here if None. The numbers do not depend on it. ``points30``: the first mode's 30-point
    experiment already running (an object with ``result()``, e.g. a task that also draws its
    figures), else it is run here. The findings (:data:`FINDING_VARIANTS`) are judged in the
    encoder mode's ensembles. ``en_machines``: the reduced E_n coverage check of the task
    uncertainty (:func:`sim.metrology.reduced_en_coverage`, Table 1 actual values, uncalibrated, its
    shared U from ``mc_trials`` trials per task) over that many machines, each a task; 0 leaves it out.
    ``sources`` (:data:`errors.SOURCE_SETS`): the ensembles' machines and input models (their AM, the
    findings, the Cramer-Rao bound); ``"all"`` adds the guides, joints, lasers and a temperature field
    to every machine and the same sources to the AM (:func:`~.ensemble.ensemble_check`), and the
    ensembles on the elastic-thermal twin (``frame="elastic"``: the physical machine with its tubes
    drawn, every estimate compensated; :func:`elastic_ensemble_modes`) of ``elastic_machines``
    machines each (0 leaves them out; :data:`ELASTIC_MACHINES`). The other checks are the same
    either way. ``on_nominal(nominal)``: called with the nominal agreement as soon as it is done
    (with an executor on a thread of this process while the other checks run, e.g. to log it;
    its error is raised here), before this returns."""
    if not (isinstance(en_machines, (int, np.integer)) and en_machines >= 0):
        raise SimInputError(f"en_machines must be an integer >= 0, got {en_machines!r}")
    if sources not in SOURCE_SETS:
        raise SimInputError(f"sources must be one of {SOURCE_SETS}, got {sources!r}")
    if not (isinstance(elastic_machines, (int, np.integer)) and (elastic_machines == 0 or elastic_machines >= 10)):
        raise SimInputError(f"elastic_machines must be 0 or an integer >= 10, got {elastic_machines!r}")
    t0 = time.perf_counter()
    elastic_on = sources == "all" and elastic_machines > 0
    el_modes = elastic_ensemble_modes(modes)
    tips = measuring_points(geometry) if points is None else np.asarray(points, float)
    modes = tuple(dict.fromkeys(modes))

    def stage(name):
        return (lambda done, total: progress(name, done, total)) if progress else None

    def variants(t, mode):  # the findings: other mappings judged on the same machines
        if mode != "encoder":
            return {}
        return {label: InputModel.from_table(geometry, t, mapping=m, sources=sources)
                for label, m in FINDING_VARIANTS.items()}

    def checks(t, errors):
        return tuple(ensemble_check(geometry, tips, values=t, machines=machines, seed=seed, mc_trials=mc_trials,
                                    mode=mode, variants=variants(t, mode), errors=errors, sources=sources)
                     for mode in modes)

    def elastic_checks(t, errors):  # the elastic-thermal twin's ensembles
        return tuple(ensemble_check(geometry, tips, values=t, machines=elastic_machines, seed=seed,
                                    mc_trials=mc_trials, mode=mode, errors=errors, sources="all", frame="elastic")
                     for mode in el_modes)

    def elastic_errors(t, executor=None):
        return ensemble_errors(geometry, inverse(geometry, tips), values=t, machines=elastic_machines, seed=seed,
                               modes=el_modes, executor=executor, progress=stage(f"elastic-thermal ensemble ({t})"),
                               wait=executor is None, sources="all", frame="elastic")

    if executor is not None:  # every task submitted first: the workers never wait on this process
        nominal_f = executor.submit(_nominal_task, geometry, configurations, seed)
        elastic_f = executor.submit(elastic_check, geometry, configurations=configurations, seed=seed, points=tips)
        p30_f = [points30 if (points30 is not None and k == 0) else executor.submit(
            points30_experiment, geometry, tips, seed=seed, mc_trials=mc_trials, mode=mode)
            for k, mode in enumerate(modes)]
        motors = inverse(geometry, tips)
        pending = {t: ensemble_errors(geometry, motors, values=t, machines=machines, seed=seed, modes=modes,
                                      executor=executor, progress=stage(f"ensemble ({t})"), wait=False,
                                      sources=sources)
                   for t in values}
        pending_el = {t: elastic_errors(t, executor) for t in values} if elastic_on else {}
        en = reduced_en_coverage(geometry, machines=en_machines, seed=seed, nominal_trials=mc_trials,
                                 executor=executor, wait=False) if en_machines else None
        # the column check's own Jacobians on a thread: its tasks join the queue now, not after the
        # ensembles' AM and MC below (the workers never wait for this process). The E_n coverage's
        # shared uncalibrated U on a second thread, now, while this process would wait for the
        # ensembles' first machines, not after the last task (it was most of the tail: ~0.3 s of
        # one core with the other idle); ``on_nominal`` on a third. Their progress is shown when they
        # are done (two bars drawn from two threads would garble the line); on an interrupt this
        # function does not wait for them (their pending work is cancelled; the interpreter joins
        # them at its exit).
        here = ThreadPoolExecutor(3)
        try:
            columns_f = here.submit(column_check, geometry, tips, executor=executor)
            en_f = here.submit(en.result) if en is not None else None
            hook_f = here.submit(lambda: on_nominal(nominal_f.result())) if on_nominal is not None else None
            thermal, bounds = _here(geometry, tips, values, sources)  # while the workers run the tasks
            ensembles = sum((checks(t, pending[t]) for t in values), ())
            elastic_ens = sum((elastic_checks(t, pending_el[t]) for t in pending_el), ())
            columns = columns_f.result()
            en = en_f.result() if en_f is not None else None
            if hook_f is not None:
                hook_f.result()
        finally:
            here.shutdown(wait=False, cancel_futures=True)
        if progress is not None:
            progress("column check", 1, 1)
            if en is not None:
                progress("E_n coverage", 1, 1)
        nominal = nominal_f.result()  # its machine is None: the log rebuilds the nominal machine
        p30 = tuple(f.result() for f in p30_f)
        elastic = elastic_f.result()
    else:
        nominal = nominal_agreement(geometry, configurations=configurations, seed=seed)
        if on_nominal is not None:
            on_nominal(nominal)
        columns = column_check(geometry, tips, progress=stage("column check"))
        motors = inverse(geometry, tips)
        ensembles = sum((checks(t, ensemble_errors(geometry, motors, values=t, machines=machines, seed=seed,
                                                   modes=modes, progress=stage(f"ensemble ({t})"),
                                                   sources=sources))
                         for t in values), ())
        elastic_ens = sum((elastic_checks(t, elastic_errors(t)) for t in values), ()) if elastic_on else ()
        p30 = tuple(points30.result() if (points30 is not None and k == 0) else
                    points30_experiment(geometry, tips, seed=seed, mc_trials=mc_trials, mode=mode)
                    for k, mode in enumerate(modes))
        elastic = elastic_check(geometry, configurations=configurations, seed=seed, points=tips)
        en = reduced_en_coverage(geometry, machines=en_machines, seed=seed, nominal_trials=mc_trials,
                                 progress=stage("E_n coverage")) if en_machines else None
        thermal, bounds = _here(geometry, tips, values, sources)
    if en is not None and not isinstance(en, EnCoverage):  # submitted: its shared U here, then its machines
        en = en.result()
    if progress is not None:
        progress("nominal agreement", 1, 1)
    settings = {"machines": machines, "seed": seed, "points": len(tips), "configurations": configurations,
                "mc_trials": mc_trials, "values": list(values), "mode": modes[0], "modes": list(modes),
                "mapping": "physics", "column_delta_m": columns.delta,
                "frame": {"geometric checks": "rigid", "elastic checks": "elastic"},
                "fused_weights": "the readings' covariance of Table 1's input model (ensembles: of their column; "
                                 "nominal agreement and column check: actual values) at the nominal state",
                "geometry": geometry.source or geometry.name, "en_machines": en_machines, "sources": sources,
                "elastic_machines": elastic_machines if elastic_on else 0,
                "elastic_modes": list(el_modes) if elastic_on else []}
    return Validation(settings=settings, nominal=nominal, columns=columns, ensembles=ensembles,
                      points30=p30[0], thermal=thermal, wall_seconds=time.perf_counter() - t0, elastic=elastic,
                      points30_modes=p30, bound_sigma=bounds, en_coverage=en, elastic_ensembles=elastic_ens)
