"""Check: many virtual machines against the analytic model (the spread of their errors).

:func:`ensemble_check`
    M virtual machines drawn from a Table 1 column (seeded; each source split into its
    systematic and random parts, :meth:`~sim.perturb.Perturbation.draw`) measure the
    measuring points. Per point and axis, the spread of the simulated estimation error
    across the machines, s, is compared with the analytic sigma (AM, Eq 10) and the Monte
    Carlo sigma (MC): the ratio s / sigma_AM with its confidence interval from the chi-square
    distribution of (M - 1) s^2 / sigma^2. The check passes when every interval contains 1,
    the intervals being simultaneous (Bonferroni over the 3 n intervals): that, and nothing
    else, is the verdict.

    The AM under test is the project's (``InputModel.from_table(..., mapping="physics")``).
    Other input models (``variants``, e.g. the paper's mapping of eb) are judged on the same
    machines by the same rule, as findings: they never change the check's verdict. A model
    whose intervals do not all contain 1 gets a diagnosis (information only): the Table 1
    source whose removal from its AM brings every interval to contain 1 (the best fit if
    several do, under its own Bonferroni level over those intervals), and how much too large
    that source makes the AM.

    Every measuring mode (:data:`kinematics.MODES`) is judged on the same machines: the fused
    mode weighted by the readings' covariance of the Table 1 column's input model at the nominal
    state (also the weights in its AM and MC); the paper mode at the points where its first order
    holds (``first_order_ok`` of its AM: elsewhere its gain makes the AM meaningless).

    With ``sources="all"`` (:data:`errors.SOURCE_SETS`) every machine also holds its guides,
    joints and lasers (:data:`sim.COMPONENT_SOURCES`, seeded profiles of
    :meth:`~sim.perturb.Perturbation.draw`) and stands in its own temperature field
    (:func:`machine_temperature`, drawn with the thermal epsilons), and the AM under test is
    ``InputModel.from_table(..., sources="all")``: the same distribution, the same rule.
    ``components`` names a subset of the component sources (the others left out of twin and AM),
    e.g. without the lasers' linearity, which holds 98 % of the variance with all sources.
    The elastic terms (the leg tubes' modulus and wall, what the compensation of the frame's
    deflection gets wrong: :mod:`errors.elastic`) are left out of the AM (epsilon 0) on the rigid
    frame (``frame="rigid"``, the default): its machines have no deflection to compensate.

    ``frame="elastic"`` (with ``sources="all"``): the elastic-thermal twin. Every machine is the
    physical machine (:mod:`sim.elastic`, bearings as the machine file says, gravity on) whose
    leg tubes are drawn too (:func:`machine_tubes`: the modulus and the wall from the machine
    file's elastic epsilons, by the table's rule, its own stream), with its Table 1 parts,
    guides, joints, lasers and temperature field as on the rigid frame; its estimates are
    compensated for the frame's weight with the machine file's (nominal) tubes
    (:func:`errors.compensation.compensated_measure`, at the twin's gravity), and the AM under
    test keeps the elastic terms. A machine costs about four of the rigid twin's (its equilibria
    and a compile of its own tubes: 63 ms against 15 ms with all sources at the 30 points, three
    modes, measured), so ``validate`` runs it on fewer machines
    (:data:`sim.validation.run.ELASTIC_MACHINES`).

    The probe error ``ep`` is not drawn (it is kept out of the AM's parameters, as in the
    paper). The machines are measured in tasks of :data:`CHUNK_MACHINES`
    (:func:`machine_errors`), on an executor when one is given; each machine's draw and noise
    seeds are spawned from ``SeedSequence([seed, values])``, so the result does not depend on
    the workers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from errors import (EXTRA_SOURCES, SOURCE_SETS, InputModel, NominalState, analytic_model, chi2_ppf, monte_carlo,
                    reading_covariance)
from errors.compensation import compensated_measure
from errors.compliance import FrameModel
from kinematics import Geometry, TemperatureField, draw_errors, inverse, lengths_from_lasers, measure

from .. import (COMPONENT_SOURCES, SOURCES, Perturbation, SimInputError, chunks, independent_seeds, measure_perturbed,
                task_seeds)
from ..engine import template
from .elastic import tubes_changed

__all__ = ["EnsembleCheck", "ModelAgreement", "ensemble_check", "ensemble_errors", "machine_errors", "PendingErrors",
           "ratio_interval", "fused_weights", "machine_temperature",
           "ensemble_inputs", "ENSEMBLE_SOURCES", "CHUNK_MACHINES", "machine_tubes", "ENSEMBLE_FRAMES"]

ENSEMBLE_SOURCES = tuple(s for s in SOURCES if s not in ("ep", "motor_path"))
_THERMAL_KEY = 0x7468726D  # the temperature field's stream of a machine's draw seed ("thrm")
_TUBE_KEY = 0x74756265  # the leg tubes' stream of a machine's draw seed ("tube")
#: the frames an ensemble's machines can have: the rigid twin (the geometric model's machine) or the
#: elastic-thermal twin (the physical machine, sources="all" only)
ENSEMBLE_FRAMES = ("rigid", "elastic")
CHUNK_MACHINES = 25  # machines per task (fixed: the tasks, and so the numbers, do not depend on the workers)


def ratio_interval(ratio, machines: int, confidence: float):
    """Interval of sigma_true / sigma_ref given the observed s / sigma_ref from ``machines``
    samples: ``ratio / sqrt(chi2_{1-a/2}/(M-1)) .. ratio / sqrt(chi2_{a/2}/(M-1))``.
    Returns (..., 2)."""
    a = 1.0 - confidence
    dof = machines - 1
    lo = np.sqrt(chi2_ppf(1 - a / 2, dof) / dof)
    hi = np.sqrt(chi2_ppf(a / 2, dof) / dof)
    r = np.asarray(ratio, float)
    return np.stack([r / lo, r / hi], axis=-1)


@dataclasses.dataclass(frozen=True, eq=False)
class ModelAgreement:
    """sigma_sim of an ensemble against one analytic model (its AM and MC), per point and axis.

    ``contains_one``: every simultaneous interval contains 1 (the verdict on this model).
    ``diagnosis`` (information only, when not ``contains_one``): the Table 1 source whose removal
    from this AM brings every interval to contain 1, ``diagnosis_ratio`` sigma_sim / sigma_AM
    without it, ``am_change`` how much too large the mean AM sigma is with it.
    """

    label: str
    mapping: str | None
    am_sigma: np.ndarray  # (n, 3) m
    mc_sigma: np.ndarray  # (n, 3) m
    ratio_sim_over_am: np.ndarray  # (n, 3)
    ratio_sim_over_mc: np.ndarray  # (n, 3)
    ci: np.ndarray  # (n, 3, 2) per-point intervals at the confidence
    ci_simultaneous: np.ndarray  # (n, 3, 2) Bonferroni over the 3 n intervals (of the points judged)
    contains_one: bool
    diagnosis: str | None
    diagnosis_ratio: np.ndarray | None
    am_change: float | None
    judged: np.ndarray | None = None  # (n,) bool: the points judged (None: all)

    @property
    def ratio_range(self) -> tuple:
        r = self.ratio_sim_over_am if self.judged is None else self.ratio_sim_over_am[self.judged]
        return float(r.min()), float(r.max())

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(self).items()}


@dataclasses.dataclass(frozen=True, eq=False)
class EnsembleCheck:
    """Spread of the simulated errors across machines vs the AM and MC (SI, per point).

    The fields from ``am_sigma`` on are those of the project's model (``model``); ``variants``
    holds the other input models judged on the same machines (findings, not the verdict).
    """

    values: str  # the Table 1 column the machines were drawn from
    mode: str
    machines: int
    seed: int
    confidence: float
    sim_sigma: np.ndarray  # (n, 3) m
    sim_mean: np.ndarray  # (n, 3) m
    model: ModelAgreement  # the AM under test
    variants: dict  # label -> ModelAgreement (findings)
    sources: str = "table"  # errors.SOURCE_SETS: Table 1's sources, or "all" (components and temperature too)
    frame: str = "rigid"  # the machines' frame: "rigid", or "elastic" (the elastic-thermal twin)

    @property
    def passed(self) -> bool:
        """Every simultaneous interval of the model under test contains 1."""
        return self.model.contains_one

    # the model under test's figures, by their former names
    am_sigma = property(lambda self: self.model.am_sigma)
    mc_sigma = property(lambda self: self.model.mc_sigma)
    ratio_sim_over_am = property(lambda self: self.model.ratio_sim_over_am)
    ratio_sim_over_mc = property(lambda self: self.model.ratio_sim_over_mc)
    ci = property(lambda self: self.model.ci)
    ci_simultaneous = property(lambda self: self.model.ci_simultaneous)
    contains_one = property(lambda self: self.model.contains_one)
    explained_by = property(lambda self: self.model.diagnosis)
    explained_ratio = property(lambda self: self.model.diagnosis_ratio)
    am_change = property(lambda self: self.model.am_change)

    def to_dict(self) -> dict:
        out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in
               (("values", self.values), ("sources", self.sources), ("frame", self.frame), ("mode", self.mode),
                ("machines", self.machines),
                ("seed", self.seed),
                ("confidence", self.confidence), ("sim_sigma", self.sim_sigma), ("sim_mean", self.sim_mean))}
        out.update(passed=self.passed, model=self.model.to_dict(),
                   variants={k: v.to_dict() for k, v in self.variants.items()})
        return out


_TABLE_KEY = {"design": 1, "actual": 2}  # the two ensembles of one seed draw different machines


def _check_frame(frame: str, source_set: str) -> None:
    if frame not in ENSEMBLE_FRAMES:
        raise SimInputError(f"frame must be one of {ENSEMBLE_FRAMES}, got {frame!r}")
    if frame == "elastic" and source_set != "all":
        raise SimInputError('the elastic-thermal ensemble holds every source: frame="elastic" needs sources="all"')


def _components(source_set: str, components) -> tuple:
    """The component sources the machines draw (none for Table 1's sources; all by default)."""
    if source_set not in SOURCE_SETS:
        raise SimInputError(f"sources must be one of {SOURCE_SETS}, got {source_set!r}")
    if source_set == "table":
        if components is not None:
            raise SimInputError('components name the guides, joints and lasers of sources="all" only')
        return ()
    comps = COMPONENT_SOURCES if components is None else tuple(components)
    for c in comps:
        if c not in COMPONENT_SOURCES:
            raise SimInputError(f"unknown component source {c!r}; expected one of {COMPONENT_SOURCES}")
    return comps


def ensemble_inputs(geometry: Geometry, values: str, sources: str = "table", components=None,
                    frame: str = "rigid") -> InputModel:
    """The input model of an ensemble's machines: ``InputModel.from_table(geometry, values,
    sources=sources)``, with the component sources the machines do not draw (``components``, a
    subset of :data:`sim.COMPONENT_SOURCES`, None: all) and, on the rigid frame (no deflection to
    compensate), the elastic terms at epsilon 0 (``frame="elastic"`` keeps them)."""
    comps = _components(sources, components)
    _check_frame(frame, sources)
    inputs = InputModel.from_table(geometry, values, sources=sources)
    elastic = set(EXTRA_SOURCES["elastic"](geometry)) if (sources == "all" and frame == "rigid") else set()
    for c in inputs.extra_sources:
        if (c in COMPONENT_SOURCES and c not in comps) or c in elastic:
            inputs = inputs.scaled(c, 0.0)
    return inputs


def fused_weights(geometry: Geometry, values: str, motors, source_set: str = "table", components=None,
                  frame: str = "rigid") -> np.ndarray:
    """The fused mode's weights in an ensemble of Table 1 column ``values``: the readings'
    covariance (n, 6, 6) m^2 of its input model (:func:`ensemble_inputs`) at the nominal state of
    ``motors`` (n, 3) m."""
    state = NominalState.from_motors(geometry, np.asarray(motors, float))
    return reading_covariance(state, ensemble_inputs(geometry, values, source_set, components, frame))


def machine_temperature(geometry: Geometry, values: str, seed: int) -> TemperatureField:
    """The temperature field of the machine of draw seed ``seed`` in an ensemble with all sources:
    the offset at O and each gradient component drawn with the machine file's thermal epsilons
    (``[thermal]``), sigma by the table's rule and from its distribution, as
    ``InputModel.from_table(geometry, values, sources="all")`` assumes; from its own stream
    ``independent_seeds(seed, 1, key)`` (the Table 1 and component draws do not change)."""
    t = geometry.error_table(values)
    th = geometry.physics.thermal
    rng = np.random.default_rng(independent_seeds(seed, 1, _THERMAL_KEY)[0])
    offset = float(draw_errors(rng, t.standard_uncertainty(th.offset_epsilon), t.distribution))
    gradient = draw_errors(rng, t.standard_uncertainty(th.gradient_epsilon), t.distribution, size=3)
    return TemperatureField(offset=offset, gradient=tuple(float(v) for v in gradient))


def machine_tubes(geometry: Geometry, values: str, seed: int) -> dict:
    """The leg tubes of the machine of draw seed ``seed`` in the elastic-thermal ensemble, as the
    elastic terms (model - truth): ``{"dE_rel": relative, "dwall": m}`` drawn with the machine
    file's epsilons (``[frame.legs]``), sigma by the table's rule and from its distribution, as
    ``InputModel.from_table(geometry, values, sources="all")`` assumes; from its own stream
    ``independent_seeds(seed, 1, key)`` (no other draw changes). The twin's tubes:
    :func:`sim.validation.elastic.tubes_changed`."""
    t = geometry.error_table(values)
    legs = geometry.physics.legs
    rng = np.random.default_rng(independent_seeds(seed, 1, _TUBE_KEY)[0])
    return {name: float(draw_errors(rng, t.standard_uncertainty(eps), t.distribution))
            for name, eps in (("dE_rel", legs.youngs_modulus_epsilon), ("dwall", legs.wall_epsilon))}


def machine_errors(seeds, geometry: Geometry, values: str, motors, modes=("encoder",), sources=ENSEMBLE_SOURCES,
                   strict: bool = True, source_set: str = "table", components=None, frame: str = "rigid") -> dict:
    """One task of an ensemble: the machines of ``seeds`` ((draw seed, noise seed) each) drawn
    from Table 1 column ``values``, each measuring ``motors`` (n, 3) m with its random parts;
    returns ``{mode: (machines, n, 3) m}`` estimate minus true tip (the estimates of the task's
    machines in one batch; ``strict=False``: NaN where a mode has no solution; the fused mode
    weighted by :func:`fused_weights`). ``source_set="all"``: each machine also draws its guides,
    joints and lasers (:data:`sim.COMPONENT_SOURCES`) and stands in its own temperature field
    (:func:`machine_temperature`), the sources of ``InputModel.from_table(..., sources="all")``;
    ``components`` (None: all) which of the guides', joints' and lasers' sources they draw.
    ``frame="elastic"`` (with ``source_set="all"``): the elastic-thermal twin, each machine's tubes
    drawn too (:func:`machine_tubes`), its estimates compensated with the nominal tubes (module
    docstring)."""
    comps = _components(source_set, components)
    _check_frame(frame, source_set)
    z = np.asarray(motors, float)
    extra = source_set == "all"
    elastic = frame == "elastic"
    sources = tuple(sources) + tuple(c for c in comps if c not in sources)
    enc, las, tip = [], [], []
    for draw_seed, noise_seed in seeds:
        pert = Perturbation.draw(geometry, values, seed=draw_seed, sources=sources)
        field = machine_temperature(geometry, values, draw_seed) if extra else None
        truth = tubes_changed(geometry, machine_tubes(geometry, values, draw_seed)) if elastic else geometry
        qs = measure_perturbed(truth, pert, z, seed=noise_seed, random=True, temperature=field, frame=frame)
        enc.append(qs.encoders), las.append(qs.lasers), tip.append(qs.tip_true)
    k, n = len(enc), len(z)
    e, l_, t = (np.concatenate(a) if k else np.zeros((0, 3)) for a in (enc, las, tip))
    cov = (np.tile(fused_weights(geometry, values, z, source_set, components, frame), (k, 1, 1))
           if "fused" in modes else None)
    lengths = lengths_from_lasers(geometry, l_)
    if elastic:  # the measuring model compensates the frame's weight with the machine file's tubes
        g = tuple(float(v) for v in template(geometry, frame="elastic").model.opt.gravity)
        nominal = FrameModel.from_geometry(geometry, gravity=g)

        def estimate(mode, **kw):
            return compensated_measure(geometry, e, lengths, mode=mode, frame=nominal, **kw)
    else:
        def estimate(mode, **kw):
            return measure(geometry, e, lengths, mode=mode, **kw)
    # the paper mode has no answer where a machine's Eq (5) has no real root: NaN there (those points
    # are not judged: its first order fails near level pivots)
    return {mode: (estimate(mode, strict=strict and mode != "paper",
                            covariance=cov if mode == "fused" else None).tip - t).reshape(k, n, 3)
            for mode in modes}


class PendingErrors:
    """The errors of an ensemble whose tasks are running: :meth:`result` waits for them and
    returns ``{mode: (machines, n, 3) m}``."""

    def __init__(self, futures, modes, progress=None, total=0):
        self._futures, self._modes, self._progress, self._total = futures, modes, progress, total
        self._value = None

    def result(self) -> dict:
        if self._value is None:
            parts = []
            for k, f in enumerate(self._futures):
                parts.append(f.result())
                if self._progress is not None:
                    self._progress(min((k + 1) * CHUNK_MACHINES, self._total), self._total)
            self._value = {mode: np.concatenate([p[mode] for p in parts]) for mode in self._modes}
        return self._value


def ensemble_errors(geometry: Geometry, motors, *, values: str, machines: int, seed: int, modes=("encoder",),
                    executor=None, progress=None, wait: bool = True, sources: str = "table", components=None,
                    frame: str = "rigid"):
    """The estimation errors of ``machines`` machines, ``{mode: (machines, n, 3) m}``: tasks of
    :data:`CHUNK_MACHINES` machines on ``executor`` (here if None), each machine's seeds spawned
    from ``SeedSequence([seed, values])``. ``wait=False`` (with an executor) returns a
    :class:`PendingErrors` at once, the tasks submitted. ``sources`` (:data:`errors.SOURCE_SETS`):
    ``"all"`` adds the components and a temperature field to every machine (:func:`machine_errors`;
    its Table 1 draws are the same machines'; ``components`` which of the guides', joints' and lasers'
    sources, None: all); ``frame`` the machines' frame (:data:`ENSEMBLE_FRAMES`; "elastic": the
    elastic-thermal twin, with ``sources="all"``)."""
    _components(sources, components)
    _check_frame(frame, sources)
    seeds = task_seeds(seed, machines, _TABLE_KEY[values])
    tasks = chunks(seeds, CHUNK_MACHINES)
    if executor is None:
        parts = []
        for k, t in enumerate(tasks):
            parts.append(machine_errors(t, geometry, values, motors, modes, source_set=sources,
                                        components=components, frame=frame))
            if progress is not None:
                progress(min((k + 1) * CHUNK_MACHINES, machines), machines)
        return {mode: np.concatenate([p[mode] for p in parts]) for mode in modes}
    pending = PendingErrors([executor.submit(machine_errors, t, geometry, values, motors, modes, source_set=sources,
                                             components=components, frame=frame) for t in tasks],
                            modes, progress, machines)
    return pending.result() if wait else pending


def _contains_one(ci) -> bool:
    return bool(np.all((ci[..., 0] <= 1.0) & (ci[..., 1] >= 1.0)))


def _agreement(label, inputs, state, s, machines, confidence, mode, mc_rng, mc_trials) -> ModelAgreement:
    """sigma_sim ``s`` (n, 3) against the AM and MC of ``inputs``; the diagnosis if it fails
    (the paper mode judged where its first order holds)."""
    am = analytic_model(state, inputs, mode=mode)
    judged = am.first_order_ok if mode == "paper" else np.ones(len(s), bool)
    mc = monte_carlo(state[judged], inputs, mc_rng, trials=mc_trials, mode=mode)
    mc_sigma = np.full(s.shape, np.nan)
    mc_sigma[judged] = mc.sigma
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = s / am.sigma
    size = 3 * int(judged.sum())
    sim_ci = ratio_interval(ratio, machines, 1.0 - (1.0 - confidence) / size)  # Bonferroni, 3 n
    contains = _contains_one(sim_ci[judged])
    best = None
    if not contains:  # information only: which source, left out, would make every interval contain 1
        level = 1.0 - (1.0 - confidence) / (size * len(inputs.sources))
        for source in inputs.sources:
            reduced = analytic_model(state, inputs.scaled(source, 0.0), mode=mode).sigma
            with np.errstate(divide="ignore", invalid="ignore"):
                r2 = s / reduced
            r2 = r2[judged]
            if not np.all(np.isfinite(r2)) or not _contains_one(ratio_interval(r2, machines, level)):
                continue
            misfit = float(np.max(np.abs(np.log(r2))))
            if best is None or misfit < best[0]:
                best = (misfit, source, r2, float(np.mean(am.sigma) / np.mean(reduced) - 1.0))
    _, diag, diag_ratio, change = best if best is not None else (None, None, None, None)
    return ModelAgreement(label=label, mapping=inputs.mapping, am_sigma=am.sigma, mc_sigma=mc_sigma,
                          ratio_sim_over_am=ratio, ratio_sim_over_mc=s / mc_sigma,
                          ci=ratio_interval(ratio, machines, confidence), ci_simultaneous=sim_ci,
                          contains_one=contains, diagnosis=diag, diagnosis_ratio=diag_ratio, am_change=change,
                          judged=None if np.all(judged) else judged)


def ensemble_check(geometry: Geometry, points, *, values: str = "actual", machines: int = 500, seed: int = 0,
                   mode: str = "encoder", mc_trials: int = 10_000, confidence: float = 0.99,
                   inputs: InputModel | None = None, variants=None, executor=None, progress=None,
                   errors=None, sources: str = "table", components=None, frame: str = "rigid") -> EnsembleCheck:
    """See the module docstring. ``progress(done, total)`` as the machines are done;
    ``executor`` (:func:`sim.executor`) runs them (here if None; the numbers are the same);
    ``errors``: the machines' errors already submitted (:func:`ensemble_errors` with
    ``wait=False``, for these points, values, machines and seed): the AM and MC are computed
    while they run.

    ``inputs`` is the AM's input model under test (default: Table 1 column ``values`` with the
    project's mapping); ``variants`` maps labels to other input models judged on the same
    machines (findings). The machines are always drawn from ``values`` (a test passes a wrong
    model to see the check fail).

    ``sources`` (:data:`errors.SOURCE_SETS`): ``"table"`` Table 1's sources (the machines and the
    AM); ``"all"`` every machine also holds its guides, joints and lasers and stands in a
    temperature field (:func:`machine_errors`), and the default AM is
    ``InputModel.from_table(geometry, values, sources="all")``: the same rule judges it.
    ``components`` (with ``"all"``; None: all) the guides', joints' and lasers' sources the machines
    draw, the others at epsilon 0 in the default AM (:func:`ensemble_inputs`): e.g. without the
    lasers' linearity, which holds 98 % of the variance with all sources, so that the guides' and
    joints' become visible. ``frame`` (:data:`ENSEMBLE_FRAMES`): the machines' frame; "elastic" the
    elastic-thermal twin (module docstring), its default AM with the elastic terms.
    """
    _components(sources, components)
    _check_frame(frame, sources)
    if machines < 10:
        raise SimInputError(f"machines must be >= 10 for a spread, got {machines}")
    if values not in _TABLE_KEY:
        raise SimInputError(f"values must be one of {sorted(_TABLE_KEY)}, got {values!r}")
    tips = np.asarray(points, float)
    motors = inverse(geometry, tips)
    state = NominalState.from_tips(geometry, tips, motors=motors)
    if errors is None:
        errors = ensemble_errors(geometry, motors, values=values, machines=machines, seed=seed, modes=(mode,),
                                 executor=executor, progress=progress, wait=executor is None, sources=sources,
                                 components=components, frame=frame)
    inputs = ensemble_inputs(geometry, values, sources, components, frame) if inputs is None else inputs
    models = {"model": inputs, **dict(variants or {})}
    mc_seeds = independent_seeds(seed, len(models), _TABLE_KEY[values], machines)
    err = (errors.result() if isinstance(errors, PendingErrors) else errors)[mode]
    s = err.std(axis=0, ddof=1)
    judged = {label: _agreement(label, m, state, s, machines, confidence, mode, np.random.default_rng(k), mc_trials)
              for (label, m), k in zip(models.items(), mc_seeds)}
    model = judged.pop("model")
    return EnsembleCheck(values=values, mode=mode, machines=machines, seed=seed, confidence=confidence,
                         sim_sigma=s, sim_mean=err.mean(axis=0), model=model, variants=judged, sources=sources,
                         frame=frame)
