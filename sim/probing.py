"""The probing model on the twin: a touch-trigger probe whose touch is found in the physics.

A touch (:meth:`Prober.touch`) of a planned surface point with outward normal n along the unit
approach direction d:

1. The probing move: the ball centre's planned path ``x(s) = c - L d + s d``, ``s`` in [0, 2 L],
   with ``c = surface + r n`` the ball centre at first contact and L the machine file's
   approach distance. The motors are commanded by the measuring model's inverse kinematics of
   x(s) (the machine plans with the geometry it believes in, the nominal or a calibrated one);
   the perturbed twin's ball goes where its true geometry takes it.
2. The trigger: the probe triggers where the signed distance between the twin's probe ball
   (geom ``probe``) and the artefact's geom, ``mujoco.mj_geomDistance`` on the quasi-static
   machine (:meth:`sim.machine.VirtualMachine.measure`), reaches ``-(p0 + dp)``: the nominal
   pre-travel p0 plus this touch's pre-travel variation dp, of standard deviation u(ep) (Table 1's
   probe error ep read as the probe's repeatability, :meth:`kinematics.ErrorSources.standard_uncertainty`)
   from the column's distribution. Found by bracketing (the nominal contact, then secant
   steps outward to 2 L; no sign change there is a miss) and the Illinois variant of regula
   falsi to ``|distance + p0 + dp| <= tol`` (1e-12 m).
3. The latch: the sensors are read ``v tau`` (approach speed x trigger latency) further along
   the path, with the perturbation's random parts (laser noise) drawn for that reading; the
   recorded point is the measuring model's estimate from those sensors in the prober's
   ``mode`` (``kinematics.measure``: encoder by default, paper, mechanism; ``fused``: all six
   readings weighted by a Table 1 reading model, :func:`errors.fused_estimate`): the ball
   centre as the machine sees it. Tip correction is the task's (:mod:`errors.metrology.features`).

A contact whose normal (the gradient of the artefact's exact signed distance at the ball
centre) is more than :data:`MAX_NORMAL_ANGLE` from the planned normal is an edge or a different
face: the probing direction misses the planned surface (:class:`ProbingError`).

Random parts. The twin draws a perturbation's random parts afresh for each quasi-static
configuration; a touch is a search over many configurations that must all see the same
machine. So the random parts that move the mechanism are taken out of the twin
(:func:`probing_perturbation`): the backlash repeatability (em's random gap, which moves the
carriage against its encoder) becomes the equivalent encoder noise of the same standard
deviation, added at the latch; any other random part that moves the mechanism is refused.
The sensor-only random parts (ed laser noise; ecos, eab) stay in the twin, drawn at the latch.
The probe ball geom is placed on the ``tip`` site, so an ep offset moves the ball that touches.
"""

from __future__ import annotations

import dataclasses
import math
import weakref

import numpy as np

from kinematics import (DISTRIBUTIONS, MODES, Geometry, TetracmmError, draw_errors, inverse, lengths_from_lasers, measure,
                        reachable)

from .artefacts import scene_spec
from .exceptions import SimError
from .machine import VirtualMachine, check_readings
from .perturb import Perturbation, inject
from .seeding import independent_seeds
from .template import share_spec

__all__ = ["ProbingError", "ArtefactOutOfWorkspace", "Touch", "Prober", "probing_perturbation",
           "MOVING_SOURCES", "MAX_NORMAL_ANGLE"]

#: sources whose random parts move the mechanism (refused by the probing model, em excepted)
MOVING_SOURCES = ("es", "eb", "em", "etheta", "ep", "motor_path")
MAX_NORMAL_ANGLE = 0.05  # rad


class ProbingError(SimError):
    """A touch failed: the probe missed the artefact, started inside it, or touched an edge."""


_REACHABLE: "weakref.WeakKeyDictionary[Geometry, dict]" = weakref.WeakKeyDictionary()
_SCENES: "weakref.WeakKeyDictionary[Geometry, dict]" = weakref.WeakKeyDictionary()


def _scene(geometry, shapes, spec):
    """``sim.artefacts.scene_spec``, the same object for the same geometry and shapes (without an
    explicit ``spec``), so that every twin of an ensemble shares its compiled template."""
    if spec is not None:
        return scene_spec(geometry, shapes, spec)
    cache = _SCENES.setdefault(geometry, {})
    key = tuple((s.name, s.kind, np.asarray(s.centre, float).tobytes(), np.asarray(s.rotation, float).tobytes(),
                 np.asarray(s.half, float).tobytes()) for s in shapes)
    out = cache.get(key)
    if out is None:
        out = cache[key] = share_spec(scene_spec(geometry, shapes))  # made here, never edited: shared
        if len(cache) > 16:
            cache.pop(next(iter(cache)))
    return out


def _reachable(geometry, pts):
    """``kinematics.reachable``'s ``(ok, rejected)`` at ``pts`` (cached per geometry and points:
    every machine of an ensemble checks the same plans with the same measuring geometry)."""
    cache = _REACHABLE.setdefault(geometry, {})
    key = np.ascontiguousarray(pts, dtype=float).tobytes()
    hit = cache.get(key)
    if hit is None:
        ok, _, rejected = reachable(geometry, pts)
        hit = cache[key] = (ok, rejected)
        if len(cache) > 64:
            cache.pop(next(iter(cache)))
    return hit


class _Fallback(Exception):
    """The batched touches cannot promise the reference's result here (:meth:`Prober.run`)."""


#: what makes the batched touches leave a plan to the reference (Prober.run): their own refusal, and the
#: library's errors, which the reference raises for the same inputs (a failing touch, an unreachable point,
#: a projection that fails, a laser that misses); any other exception is a bug and propagates
_FALLBACK_ERRORS = (_Fallback, TetracmmError)


class ArtefactOutOfWorkspace(SimError):
    """An artefact's probing path leaves the machine's workspace."""


def probing_perturbation(perturbation: Perturbation):
    """``(perturbation without the random parts that move the mechanism, encoder sigma (3,) m)``:
    em's random gap becomes encoder noise of the same sigma (module docstring)."""
    enc = np.zeros(3)
    out = []
    for inj in perturbation.injections:
        if inj.has_random and inj.source in MOVING_SOURCES:
            if inj.source != "em":
                raise ProbingError(f"the random part of {inj.source} (leg {inj.leg}) moves the mechanism during a "
                                   "touch; the probing model takes random sensor errors and the em repeatability only")
            enc["abc".index(inj.leg)] = float(inj.random["gap"])
            inj = inject("em", inj.leg, gap=float(inj.systematic["gap"]))
        out.append(inj)
    return dataclasses.replace(perturbation, injections=tuple(out)), enc


@dataclasses.dataclass(frozen=True, eq=False)
class Touch:
    """One touch (SI): the plan (``target``, ``surface``, ``normal``, ``approach``, path ``start``),
    the drawn ``pretravel``, the trigger (path parameter ``s``, achieved signed ``distance``,
    ``evaluations``), the latch (``motors``, ``encoders``, ``lasers``, the true ball centre
    ``centre_true``) and the recorded ball centre ``centre`` (the machine's estimate)."""

    target: str
    surface: np.ndarray
    normal: np.ndarray
    approach: np.ndarray
    start: np.ndarray
    pretravel: float
    s: float
    distance: float
    evaluations: int
    motors: np.ndarray
    encoders: np.ndarray
    lasers: np.ndarray
    centre_true: np.ndarray
    centre: np.ndarray


class Prober:
    """The twin with artefacts and a probe (module docstring).

    Parameters
    ----------
    geometry : Geometry        the nominal machine the twin is generated from (with ``[probe]``)
    shapes : iterable of errors.metrology.Shape   the artefacts in the scene
    perturbation : Perturbation, optional   the twin's errors (none: the nominal machine)
    measuring : Geometry, optional   the measuring model's geometry (default ``geometry``)
    pretravel_sigma : m        standard deviation of the pre-travel variation per touch
    pretravel_distribution : "normal" | "uniform"   its draw (:func:`kinematics.draw_errors`)
    seed : int                 seed of the twin's random parts and of the probe's
    tol : m                    trigger tolerance on the signed distance
    spec : mujoco.MjSpec, optional   the machine model to add the artefacts to
    mode : one of kinematics.MODES   the measuring model's mode for the recorded centre
    weights : errors.ReadingModel or errors.InputModel   the fused mode's reading model
    """

    def __init__(self, geometry: Geometry, shapes, *, perturbation: Perturbation | None = None,
                 measuring: Geometry | None = None, pretravel_sigma: float = 0.0,
                 pretravel_distribution: str = "normal", seed: int = 0, tol: float = 1e-12, spec=None,
                 mode: str = "encoder", weights=None):
        import mujoco

        if geometry.probe is None:
            raise SimError("the machine file has no [probe] section")
        if not (math.isfinite(pretravel_sigma) and pretravel_sigma >= 0):
            raise ProbingError(f"pretravel_sigma must be finite and >= 0, got {pretravel_sigma}")
        if mode not in MODES:
            raise ProbingError(f"mode must be one of {MODES}, got {mode!r}")
        if mode == "fused" and weights is None:
            raise ProbingError("the fused mode needs its reading model (weights=, an errors.ReadingModel)")
        self.mode, self.weights = mode, weights
        self.pretravel_distribution = pretravel_distribution
        if pretravel_distribution not in DISTRIBUTIONS:
            raise ProbingError(f"pretravel_distribution must be one of {DISTRIBUTIONS}, got {pretravel_distribution!r}")
        self.geometry, self.probe = geometry, geometry.probe
        self.measuring = geometry if measuring is None else measuring
        self.shapes = {s.name: s for s in shapes}
        pert, self.encoder_sigma = probing_perturbation(Perturbation.none() if perturbation is None else perturbation)
        vm_seed, probe_seed = independent_seeds(seed, 2, 1405)
        self.vm = VirtualMachine(geometry, pert, spec=_scene(geometry, tuple(self.shapes.values()), spec), seed=vm_seed)
        self.rng = np.random.default_rng(probe_seed)
        self.pretravel_sigma, self.tol = float(pretravel_sigma), float(tol)
        m = self.vm.model
        self._probe = m.geom("probe").id
        self._tip_site = m.site("tip").id
        m.geom_pos[self._probe] = m.site_pos[self._tip_site]  # the ball is where the tip site is (ep)
        m.geom_rbound[self._probe] = self.probe.tip_radius
        self._geoms = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name) for name in self.shapes}
        self.evaluations = 0
        self.batched_runs = 0  # plans run by the batched path (Prober.run)

    # ---- the physics ----------------------------------------------------------------------------
    def _state(self, x, z_start, hint, random=False):
        """Command the ball centre to x (3,) (approached from ``z_start``): ``(QuasiStatic, motors)``."""
        z = inverse(self.measuring, x, initial=hint, check_limits=False)
        configs = np.stack([z_start, z]) if self.vm.has_backlash else z[None]
        q = self.vm.measure(configs, random=random)
        if not np.array_equal(self.vm.data.site_xpos[self._tip_site], q.tip_true[-1]):
            raise SimError("the twin's data does not hold the last measured configuration")
        self.evaluations += 1
        return q, z

    def _distance(self, target: str) -> float:
        import mujoco

        return float(mujoco.mj_geomDistance(self.vm.model, self.vm.data, self._probe, self._geoms[target], 1.0, None))

    def check_reachable(self, plan) -> None:
        """Raise :class:`ArtefactOutOfWorkspace` unless every touch's probing path lies in the workspace."""
        c = plan.contact_centres(self.probe)
        L = self.probe.approach_distance
        pts = np.concatenate([c - L * plan.approach, c, c + L * plan.approach])
        ok, rejected = _reachable(self.measuring, pts)
        if not np.all(ok):
            k = int(np.argmin(ok))
            why = ", ".join(name for name, r in rejected.items() if r[k]) or "unreachable"
            target = plan.targets[k % len(plan)]
            raise ArtefactOutOfWorkspace(f"artefact {target!r}: the probing path at {np.round(pts[k] * 1e3, 3).tolist()} mm "
                                         f"is outside the workspace ({why})")

    def _plan_touch(self, target, surface, normal, approach):
        """A touch's path and pre-travel, as :meth:`touch` takes them (draws the pre-travel)."""
        if target not in self._geoms:
            raise ProbingError(f"no artefact shape named {target!r} in the scene; have {sorted(self._geoms)}")
        p = self.probe
        surface, normal = np.asarray(surface, float), np.asarray(normal, float)
        d = np.asarray(approach, float) / np.linalg.norm(approach)
        start = surface + p.tip_radius * normal - p.approach_distance * d
        depth = p.pretravel + (float(draw_errors(self.rng, self.pretravel_sigma, self.pretravel_distribution))
                               if self.pretravel_sigma else 0.0)
        if not 0.0 <= depth < p.tip_radius:
            raise ProbingError(f"drawn pre-travel {depth} m is outside [0, tip radius)")
        return surface, normal, d, start, depth

    def _trigger(self, target, start, d, depth):
        """The trigger search (module docstring) as a coroutine: yields each path parameter s at
        which it needs ``f(s)`` (the signed distance there plus ``depth``) and is sent that value;
        returns ``(s, f(s))`` at the trigger. The same steps whoever evaluates f (:meth:`touch`
        one configuration at a time, :meth:`run` every touch of a plan in one batch)."""
        L = self.probe.approach_distance
        fa, a = (yield 0.0), 0.0
        if fa <= 0:
            raise ProbingError(f"{target!r}: the probing move starts inside the artefact (distance {fa - depth:.3e} m)")
        b = L
        fb = yield b
        while fb > 0:  # bracket: secant steps outward, at least 10 % further each time
            if b >= 2 * L:
                raise ProbingError(f"{target!r}: the probe moving along {np.round(d, 6).tolist()} from "
                                   f"{np.round(start * 1e3, 3).tolist()} mm did not touch within {2 * L * 1e3:g} mm: "
                                   "the probing direction misses the artefact")
            step = fb * (b - a) / (fa - fb) if fa > fb else np.inf
            a, fa = b, fb
            b = min(2 * L, a + max(1.1 * step, 1e-3 * L) if np.isfinite(step) else 2 * L)
            fb = yield b
        for _ in range(200):  # Illinois: regula falsi that halves the stale end's value
            s = b - fb * (b - a) / (fb - fa)
            fs = yield s
            if abs(fs) <= self.tol or abs(b - a) <= 1e-16:
                break
            if fs * fb < 0:
                a, fa = b, fb
            else:
                fa *= 0.5
            b, fb = s, fs
        if abs(fs) > self.tol:
            raise ProbingError(f"{target!r}: the trigger search stopped {abs(fs):.2e} m from the trigger distance")
        return s, fs

    def touch(self, target: str, surface, normal, approach) -> Touch:
        """Probe ``surface`` (3,) m of shape ``target`` (outward ``normal``) moving along ``approach``:
        one configuration at a time (the reference the batched :meth:`run` is held to)."""
        p = self.probe
        surface, normal, d, start, depth = self._plan_touch(target, surface, normal, approach)
        z_start = inverse(self.measuring, start, check_limits=False)
        hint = z_start
        evals = 0
        search = self._trigger(target, start, d, depth)
        try:
            s = next(search)
            while True:
                q, hint = self._state(start + s * d, z_start, hint)
                evals += 1
                s = search.send(self._distance(target) + depth)
        except StopIteration as stop:
            s, fs = stop.value
        distance = fs - depth
        centre_here = self.vm.data.site_xpos[self._tip_site].copy()
        self._check_normal(target, centre_here, normal)
        q, z = self._state(start + (s + p.overtravel) * d, z_start, hint, random=True)
        enc = q.encoders[-1] + self.encoder_sigma * self.rng.standard_normal(3)
        las = q.lasers[-1]
        est = self.estimate(enc, las)
        return Touch(target=target, surface=surface, normal=normal, approach=d, start=start, pretravel=depth, s=float(s),
                     distance=float(distance), evaluations=evals + 1, motors=z, encoders=enc, lasers=las,
                     centre_true=q.tip_true[-1].copy(), centre=np.asarray(est, float))

    def estimate(self, encoders, lasers) -> np.ndarray:
        """The ball centre (3,) m the measuring model gives for the readings (its ``mode``)."""
        lengths = lengths_from_lasers(self.measuring, lasers)
        if self.mode == "fused":
            from errors import fused_estimate

            return np.asarray(fused_estimate(self.measuring, encoders, lengths, self.weights).tip, float)
        return np.asarray(measure(self.measuring, encoders, lengths, mode=self.mode).tip, float)

    def _check_normal(self, target, centre, planned):
        shape = self.shapes[target]
        h = 1e-7
        grad = np.array([(shape.signed_distance(centre + h * e) - shape.signed_distance(centre - h * e)) / (2 * h)
                         for e in np.eye(3)])
        grad /= np.linalg.norm(grad)
        angle = math.acos(min(1.0, float(grad @ planned)))
        if angle > MAX_NORMAL_ANGLE:
            raise ProbingError(f"{target!r}: touched where the surface normal is {math.degrees(angle):.1f} deg from the "
                               "planned one (an edge or another face): the probing direction misses the planned surface")

    def run(self, plan, progress=None, *, batched: bool = True) -> tuple:
        """Every touch of ``plan`` (errors.metrology.TouchPlan), in order, after the workspace check.

        ``batched`` (default): the touches' trigger searches advance together, each step one
        batched inverse, nominal start and quasi-static solve over the touches still searching,
        then every latch in one batch (:meth:`_run_batched`); the same draws in the same order
        and the same touches, to the bit, as :meth:`touch` one after the other (``batched=False``,
        the reference; tests/test_metrology_twin.py). Where the batch cannot promise that (a
        failed touch, an unreachable point, a configuration without a nominal start, a laser
        beam missing its reflector, an order of motion other than predicted: ``_FALLBACK_ERRORS``),
        the state is rewound and the reference runs; any other exception propagates."""
        self.check_reachable(plan)
        out = None
        if batched and self._batchable():
            saved = self._snapshot()
            try:
                out = self._run_batched(plan.targets, plan.surface, plan.normal, plan.approach)
            except _FALLBACK_ERRORS:  # the reference decides (and raises its own error); a bug propagates
                self._restore(saved)
                out = None
        if out is None:
            out = []
            for k in range(len(plan)):
                out.append(self.touch(plan.targets[k], plan.surface[k], plan.normal[k], plan.approach[k]))
                if progress is not None:
                    progress(k + 1, len(plan))
            return tuple(out)
        self.batched_runs += 1
        if progress is not None:
            for k in range(len(plan)):
                progress(k + 1, len(plan))
        return out

    def run_plans(self, plans, *, batched: bool = True) -> tuple:
        """``tuple(self.run(plan) for plan in plans)``, the plans' touches batched together (every
        workspace check first; anything the batch cannot promise: rewound, then plan by plan)."""
        plans = list(plans)
        if batched and self._batchable() and plans:
            saved = self._snapshot()
            try:
                for plan in plans:
                    self.check_reachable(plan)
                touches = self._run_batched(
                    tuple(t for plan in plans for t in plan.targets), np.concatenate([plan.surface for plan in plans]),
                    np.concatenate([plan.normal for plan in plans]), np.concatenate([plan.approach for plan in plans]))
            except _FALLBACK_ERRORS:  # the reference decides (and raises its own error); a bug propagates
                self._restore(saved)
            else:
                self.batched_runs += len(plans)
                ends = np.cumsum([len(plan) for plan in plans])
                return tuple(touches[e - len(plan):e] for plan, e in zip(plans, ends))
        return tuple(self.run(plan, batched=batched) for plan in plans)

    # ---- the batched touches ------------------------------------------------------------------
    def _batchable(self) -> bool:
        e, lay = self.vm.engine, self.vm.template.layout
        if e.components is not None or e.temperature is not None or lay.elastic is not None:
            return False
        covered = set(lay.held_q.tolist()) | set(range(lay.frame_q, lay.frame_q + 7)) | set(lay.slide_q.tolist())
        return covered == set(range(lay.nq))  # a nominal start sets every coordinate (Template.prepare)

    def _snapshot(self):
        vm = self.vm
        return (self.rng.bit_generator.state, vm.rng.bit_generator.state, vm._side.copy(), vm._last.copy(),
                self.evaluations)

    def _restore(self, saved):
        vm = self.vm
        self.rng.bit_generator.state, vm.rng.bit_generator.state = saved[0], saved[1]
        vm._side, vm._last, self.evaluations = saved[2].copy(), saved[3].copy(), saved[4]

    def _sides(self, z_start, z, last, side):
        """The backlash sides :meth:`sim.engine.Engine.held_positions` gives the configurations
        ``[z_start, z]`` of one evaluation (``z`` alone without backlash) after ``last`` at ``side``:
        ``(side at z_start, side at z)`` (n, 3) each, rows independent."""
        def after(prev, cur, s0):
            step = np.sign(cur - prev)
            return np.where(step != 0, -step, s0)

        if not self.vm.has_backlash:
            at = after(last, z, side)
            return at, at
        s0 = after(last, z_start, side)
        return s0, after(z_start, z, s0)

    def _physics(self, z, z_start, sides, targets, random=False, both=False):
        """One batch of evaluations: configurations ``z`` (n, 3), each the last of a ``_state`` call
        whose first is ``z_start`` (with backlash), at ``sides``; ``both``: also solve (and return)
        the ``z_start`` rows, interleaved, as that call does. Returns the engine's arrays."""
        vm, n = self.vm, len(z)
        if vm.has_backlash:
            motors = np.stack([z_start, z], axis=1).reshape(-1, 3)
            groups = np.repeat(np.arange(n), 2)
            keep = None if both else np.arange(1, 2 * n, 2)
        else:
            motors, groups, keep = z, None, None
        prep = vm.template.prepare_groups(motors, groups, keep)
        if not np.all(prep.ok):
            raise _Fallback("a configuration without a nominal start")
        if vm.has_backlash and both:
            sides = np.stack([sides[0], sides[1]], axis=1).reshape(-1, 3)
            geoms = np.repeat([self._geoms[t] for t in targets], 2)
        else:
            sides = sides[1]
            geoms = np.array([self._geoms[t] for t in targets])
        raw, _, _ = vm.engine.measure(prep, rng=vm.rng, random=random, sides=sides,
                                      distance=None if random else (self._probe, geoms))
        try:  # every evaluation of the reference is a vm.measure, whose quasi_static checks its readings
            check_readings(vm.template.layout, prep.motors, raw)
        except SimError as e:
            raise _Fallback(str(e)) from e
        return raw, prep.motors

    def _run_batched(self, targets, surface, normal, approach):
        """The touches (targets (n,), surface, normal, approach (n, 3)) in one batch (:meth:`run`)."""
        from kinematics.mechanism import inverse_each

        p, vm, lay = self.probe, self.vm, self.vm.template.layout
        n = len(targets)
        if n == 0:
            return ()
        planned, noise = [], []
        for k in range(n):  # the prober's draws in the reference's order: pre-travel, then the latch's noise
            planned.append(self._plan_touch(targets[k], surface[k], normal[k], approach[k]))
            noise.append(self.rng.standard_normal(3))
        targets = list(targets)
        start = np.array([t[3] for t in planned])
        d = np.array([t[2] for t in planned])
        depth = [t[4] for t in planned]

        def inv(x, hint, at=None):
            """inverse_each from ``hint`` (whose forward ``at`` gives, rows of the last call's
            pose); returns z and keeps its pose in ``pose``."""
            z, err, pose[0] = inverse_each(self.measuring, x, hint, at)
            if not np.all(err <= 1e-12):
                raise _Fallback("unreachable")
            return z

        pose = [None]
        z_start = inv(start, np.zeros((n, 3)))
        start_pose = pose[0]
        searches = [self._trigger(targets[k], start[k], d[k], depth[k]) for k in range(n)]
        want = {k: next(searches[k]) for k in range(n)}
        hint = z_start.copy()
        hint_pose = tuple(a.copy() for a in start_pose)  # the forward at each touch's hint
        history = [[] for _ in range(n)]  # per touch: each evaluation's z
        result, tips = {}, {}
        # the side history: touch 0 continues the machine's; touch k > 0 follows touch k-1's latch,
        # predicted here by its first contact evaluation (s = L), checked after the latches
        last = np.repeat(vm._last[None], n, 0)
        side = np.repeat(vm._side[None], n, 0)
        first = True
        while want:
            ks = sorted(want)
            idx = np.array(ks)
            x = np.array([start[k] + want[k] * d[k] for k in ks])
            z = inv(x, hint[idx], tuple(a[idx] for a in hint_pose))
            if first:  # s = 0 and s = L of every touch in one physics batch
                ss = [want[k] for k in ks]
                if any(v != 0.0 for v in ss):
                    raise _Fallback("the search does not start at s = 0")
                zl = inv(np.array([start[k] + p.approach_distance * d[k] for k in ks]), z, pose[0])
                last[1:] = zl[:-1]
                s0 = self._sides(z_start, z, last, side)
                s1 = self._sides(z_start, zl, z, s0[1])
                zz = np.stack([z, zl], axis=1).reshape(-1, 3)
                zs = np.repeat(z_start, 2, axis=0)
                sd = (np.stack([s0[0], s1[0]], axis=1).reshape(-1, 3), np.stack([s0[1], s1[1]], axis=1).reshape(-1, 3))
                raw, _ = self._physics(zz, zs, sd, [targets[k] for k in ks for _ in range(2)])
                dist = raw["distance"].reshape(n, 2)
                tip = raw["sensordata"][:, lay.tip_sensor:lay.tip_sensor + 3].reshape(n, 2, 3)
                last, side = zl.copy(), s1[1].copy()
                hint, z_first = zl.copy(), zl.copy()
                hint_pose = tuple(a.copy() for a in pose[0])
                nxt = {}
                for j, k in enumerate(ks):
                    history[k] += [z[j], zl[j]]
                    s_next = searches[k].send(float(dist[j, 0]) + depth[k])
                    if s_next != p.approach_distance:
                        raise _Fallback("the search's second step is not s = L")
                    tips[k] = tip[j, 1]
                    try:
                        nxt[k] = searches[k].send(float(dist[j, 1]) + depth[k])
                    except StopIteration as stop:
                        result[k] = stop.value
                want, first = nxt, False
                continue
            sides = self._sides(z_start[idx], z, last[idx], side[idx])
            raw, _ = self._physics(z, z_start[idx], sides, [targets[k] for k in ks])
            tip = raw["sensordata"][:, lay.tip_sensor:lay.tip_sensor + 3]
            last[idx], side[idx], hint[idx] = z, sides[1], z
            for a, b in zip(hint_pose, pose[0]):
                a[idx] = b
            nxt = {}
            for j, k in enumerate(ks):
                history[k].append(z[j])
                tips[k] = tip[j]
                try:
                    nxt[k] = searches[k].send(float(raw["distance"][j]) + depth[k])
                except StopIteration as stop:
                    result[k] = stop.value
            want = nxt
        for k in range(n):
            self._check_normal(targets[k], tips[k].copy(), planned[k][1])
        # the latches, in one batch (the twin's random parts drawn for them in order)
        s_hit = np.array([result[k][0] for k in range(n)])
        x = start + (s_hit + p.overtravel)[:, None] * d
        zl = inv(x, hint, hint_pose)
        sides = self._sides(z_start, zl, last, side)
        raw, motors = self._physics(zl, z_start, sides, targets, random=True, both=True)
        # the side history: each touch's own is exact; touch k+1 began after touch k's latch, not
        # after its s = L (the prediction): the same sides where every motor moves the same way
        if vm.has_backlash:
            if n > 1:
                sign = np.sign(z_start[1:] - zl[:-1])
                if np.any(sign == 0) or not np.array_equal(sign, np.sign(z_start[1:] - z_first[:-1])):
                    raise _Fallback("the order of motion differs from its prediction")
            lst, sd = zl[-1].copy(), sides[1][-1].copy()
        else:  # the sides only record the motion: replayed (each motor's last move)
            lst, sd = vm._last.tolist(), vm._side.tolist()
            for k in range(n):
                for zk in [*history[k], zl[k]]:
                    for c, (new, old) in enumerate(zip(zk.tolist(), lst)):
                        if new != old:
                            sd[c] = -1.0 if new > old else 1.0
                    lst = zk.tolist()
            lst, sd = np.array(lst), np.array(sd)
        from .machine import quasi_static

        q = quasi_static(lay, motors, raw)
        row = np.arange(1, 2 * n, 2) if vm.has_backlash else np.arange(n)
        evals = [len(history[k]) + 1 for k in range(n)]
        encs = [q.encoders[row[k]] + self.encoder_sigma * noise[k] for k in range(n)]
        if self.mode == "encoder":  # row by row arithmetic (the trilateration): one call for the plan
            centres = self.estimate(np.array(encs), q.lasers[row])
        else:
            centres = [self.estimate(encs[k], q.lasers[row[k]]) for k in range(n)]
        vm._last, vm._side = lst, sd
        self.evaluations += sum(evals)
        out = []
        for k in range(n):
            surface, normal, dk, st, dep = planned[k]
            s_k, fs = result[k]
            r = row[k]
            out.append(Touch(target=targets[k], surface=surface, normal=normal, approach=dk, start=st, pretravel=dep,
                             s=float(s_k), distance=float(fs - dep), evaluations=evals[k], motors=zl[k].copy(),
                             encoders=encs[k], lasers=q.lasers[r], centre_true=q.tip_true[r].copy(),
                             centre=np.array(centres[k], float)))
        return tuple(out)
