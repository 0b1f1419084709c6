"""The quasi-static engine: one compiled model per structure, edits as model fields, a batched solve.

A :class:`~sim.template.Template` (:mod:`sim.template`) is the machine compiled once per (geometry, settings, *structure*): the
structure is the set of legs that carry a backlash joint (``em``), the only error source
that changes the kinematic tree. Every other edit of :mod:`sim.edits` writes fields of the
compiled model (``site_pos``, ``site_quat``, ``geom_pos``, ``geom_quat``, ``body_pos``,
``body_quat``, ``jnt_axis``, the backlash joints' range and limit, ``sensor_noise``), so a
machine is *loaded* into an :class:`Engine` (its own model copy and ``MjData``) by restoring
the template's fields and applying its systematic edits: no ``MjSpec`` copy, compile or
``to_xml`` per machine. The compiler's ``site_sameframe``/``geom_sameframe`` shortcuts are
switched off in the template, so a site written at ``pos="0 0 0"`` follows later edits
(``mj_setConst`` does not recompute them); :meth:`Engine.load` calls ``mj_setConst`` when
asked (dynamic runs: the constraint solver's inverse weights follow the edited geometry).

What is the same for every machine at given motor commands is computed once per template
(:meth:`Template.prepare`, cached): the batched initial guess (one ``kinematics.forward``
for all configurations) and the inverse of the nominal constraint Jacobian on the free DOFs
at each guess. The quasi-static truth of one configuration is then :func:`solve_projection`:
the held DOFs (motors, backlash gaps) fixed, the loop residual ``site1 - site2`` of the
three ``connect`` equalities from ``mj_kinematics`` only, and a chord Newton step with the
precomputed inverse (a full Newton step with the current Jacobian whenever the chord stops
contracting fast), to at most ``tol`` (1e-12 m; typically ~1e-16 m).

A perturbation's real guides, joints and lasers (``Perturbation.components``,
:mod:`sim.components`) depend on the configuration: :class:`~sim.components.ComponentHook` writes
the guide offsets at each configuration's motor coordinates before its solve, iterates the
joints' run-out to a fixed point around it (the run-out depends on the rotation the solve finds)
and adds the lasers' linearity to the readings. On the elastic frame both are the same edits of
the same fields around its equilibrium solve (the hinge springs follow the free length that the
expansion and the guides change: :mod:`sim.equilibrium` evaluates them at the current state).

The configuration solve is one function with a preallocated workspace (:class:`Layout`:
rows, free DOFs, site pairs) that returns ``(residual, iterations)``: the elastic frame's
equilibrium (constraint rows closed and generalised forces balanced on the free DOFs)
replaces it with a KKT Newton solve over the same workspace (see ``ARCHITECTURE.md``).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from kinematics import LEGS

from . import edits
from .equilibrium import EquilibriumWork
from .thermal import check_temperature, check_times, thermal_plan
from .components import ComponentHook
from .exceptions import ProjectionFailed, SimError, SimInputError
from .template import (EDITABLE_FIELDS, RECORDING_PREFIX, Layout, Prepared, Template, _inverse, structure_of,
                       template)

__all__ = ["Template", "Engine", "Layout", "Prepared", "template", "structure_of", "solve_projection",
           "EDITABLE_FIELDS", "ADDITIVE_RANDOM", "RECORDING_PREFIX"]

ADDITIVE_RANDOM = {"es": ("pivot_{leg}", "offset", (0, 1, 2)), "eb": ("runner_pivot_{leg}", "offset", (0, 1)),
                   "ed": ("laser_origin_{leg}", "bias", (2,)), "ep": ("tip", "offset", (0, 1, 2))}
_CACHE_SIZE = 16


def _field_edit(m, ids, inj, values) -> None:
    """Apply one injection's ``values`` ({parameter: array}) to the model's fields."""
    fn = edits.FIELD_EDITS.get(inj.source)
    kw = {k: (float(v) if np.ndim(v) == 0 else v) for k, v in values.items()}
    if fn is not None:
        fn(m, ids, inj.leg, **kw)
    else:  # a source without a field edit: its general edit function on the model (slower)
        edits.EDITS[inj.source][0](m, *((inj.leg,) if inj.leg is not None else ()), **kw)


class _Work:
    """The preallocated workspace of :func:`solve_projection` for one model and data."""

    def __init__(self, m, d, lay: Layout, tol: float, max_iter: int, dq=None):
        import mujoco

        self.m, self.d, self.lay, self.tol, self.max_iter = m, d, lay, tol, max_iter
        self.dq = np.zeros(m.nv) if dq is None else dq
        self.step = self.dq[lay.free]
        self.pair = lay.pair
        self.kin, self.integrate = mujoco.mj_kinematics, mujoco.mj_integratePos
        # the loop residual's buffers: both ends of the three connects (6, 3), the residual (3, 3) and its flat view
        ends = np.empty((len(lay.pair), 3))
        r = np.empty((len(lay.pair) // 2, 3))
        # what every solve reads, bound once (the data's arrays are fixed buffers: their views stay valid)
        self._bound = (m, d, self.kin, self.integrate, np.matmul, np.take, np.subtract, d.site_xpos, d.qpos,
                       self.pair, self.step, self.dq, ends, r, r.reshape(-1), ends[:len(r)], ends[len(r):],
                       tol, max_iter, (tol * 1e-2) ** 2, tol * tol)

    def solve(self, njinv, has_start: bool = True) -> tuple[float, int]:
        (m, d, kin, integrate, matmul, take, subtract, sx, q, pair, step, dq, ends, r, r9, ends1, ends2,
         tol, max_iter, floor2, tol2) = self._bound
        best2, prev2, it, res2 = math.inf, (math.inf if has_start else 0.0), 0, math.inf
        exact = False
        for it in range(max_iter + 1):
            kin(m, d)
            take(sx, pair, axis=0, out=ends, mode="clip")  # site1 - site2 of each connect, into the buffers
            subtract(ends1, ends2, out=r)
            a = r9.tolist()
            res2 = max(a[0] * a[0] + a[1] * a[1] + a[2] * a[2], a[3] * a[3] + a[4] * a[4] + a[5] * a[5],
                       a[6] * a[6] + a[7] * a[7] + a[8] * a[8])
            if res2 <= floor2 or (res2 >= 0.25 * best2 and best2 <= tol2) or it == max_iter:
                break
            if res2 < best2:
                best2 = res2
            if not exact and res2 > 1e-4 * prev2:  # the chord contracts by less than 1e-2: Newton
                import mujoco

                mujoco.mj_fwdPosition(m, d)
                njinv = -_inverse(d.efc_J[:9 * m.nv].reshape(9, m.nv)[:, self.lay.free])
                exact = True
            prev2 = res2
            matmul(njinv, r9, out=step)
            integrate(m, q, dq, 1.0)
        res = math.sqrt(res2)
        if not res <= tol:
            raise ProjectionFailed(res, tol, q[self.lay.motor_q] / self.lay.scale)
        return res, it


def solve_projection(m, d, lay: Layout, njinv, tol: float, max_iter: int, dq=None) -> tuple[float, int]:
    """Project the state in ``d`` onto the loop-closure manifold, the held DOFs fixed.

    ``njinv`` (nfree, nfree): minus the inverse Jacobian of the chord steps (the nominal
    machine's at the initial guess, :meth:`Template.prepare`; zeros: none); whenever a step
    contracts the residual by less than 1e-2 the current Jacobian is evaluated
    (``mj_fwdPosition``) and used from then on (Newton). ``dq`` (nv,) a zeroed work array.
    Stops like the reference Newton: at ``tol`` / 100, or when the residual stops halving
    below ``tol``, or after ``max_iter`` steps. Returns ``(residual m, iterations)``; raises
    :class:`ProjectionFailed` above ``tol``. The loop residual is ``site1 - site2`` of the
    three connects (``efc_pos`` of their rows, from ``mj_kinematics`` alone).
    """
    return _Work(m, d, lay, tol, max_iter, dq).solve(njinv, bool(np.any(njinv)))


class Engine:
    """A compiled model and its data for one structure, into which machines are loaded.

    ``own=True`` copies the template's model (a :class:`~sim.machine.VirtualMachine` owns
    one); :meth:`shared` gives the process's engine of a template (ensembles: one model for
    every machine of a task).
    """

    _SHARED: dict = {}

    def __init__(self, tmpl: Template):
        import mujoco

        self.template = tmpl
        self.layout = tmpl.layout
        self.model = copy.copy(tmpl.model)
        self.data = mujoco.MjData(self.model)
        self.half = np.zeros(3)  # backlash half gaps by leg
        self.components = None
        self.loaded = None
        self.temperature = None  # the loaded machine's temperature field (sim.thermal), None: at the reference
        self._sides = None  # the last batch's backlash sides by motion (held_positions)
        self._held_col = {int(q): c for c, q in enumerate(self.layout.held_q)}

    @classmethod
    def shared(cls, tmpl: Template) -> "Engine":
        e = cls._SHARED.get(id(tmpl))
        if e is None or e.template is not tmpl:
            e = cls._SHARED[id(tmpl)] = cls(tmpl)
            if len(cls._SHARED) > _CACHE_SIZE:
                cls._SHARED.pop(next(iter(cls._SHARED)))
        return e

    def load(self, perturbation, *, set_const: bool = False, temperature=None) -> None:
        """Restore the template's fields and write ``perturbation``'s systematic parts into them.

        ``temperature`` (a :class:`kinematics.TemperatureField`, None: the reference temperature)
        is the machine's thermal state: :meth:`measure` writes its expansion into the fields per
        configuration, after every other edit (:mod:`sim.thermal`)."""
        import mujoco

        temperature = check_temperature(temperature)
        m, lay = self.model, self.layout
        for k, v in self.template.fields.items():
            getattr(m, k)[:] = v
        if structure_of(perturbation) != self.template.structure:
            raise SimError(f"a perturbation with backlash on legs {structure_of(perturbation)} needs its own "
                           f"template (this one has {self.template.structure})")
        half = np.zeros(3)
        ids = self.template.ids
        for inj in perturbation.injections:
            leg, src = inj.leg, inj.source
            if src == "em":
                half[LEGS.index(leg)] += float(inj.systematic["gap"]) / 2
                continue
            _field_edit(m, ids, inj, inj.systematic)
            if src == "ed":
                n = float(inj.random["bias"])
                if n != 0.0:
                    sid = ids["sensor"][f"laser_{leg}"]
                    m.sensor_noise[sid] = math.sqrt(float(m.sensor_noise[sid]) ** 2 + n * n)
        for i, (_, _, jid) in lay.backlash.items():
            m.jnt_range[jid] = (-half[i], half[i])
            m.jnt_limited[jid] = 1 if half[i] > 0 else 0
        self.half = half
        self.components = getattr(perturbation, "components", None)  # the real guides, joints, lasers
        mujoco.mj_resetDataKeyframe(m, self.data, m.key("home").id)  # no state from the last machine
        if set_const:  # mj_setConst recomputes the same-frame shortcuts (ignoring sub-um offsets): off again
            mujoco.mj_setConst(m, self.data)
            for name in ("site_sameframe", "geom_sameframe"):
                getattr(m, name)[:] = 0
        self.loaded = perturbation
        self.temperature = temperature

    # ---- the batch ----------------------------------------------------------------------
    def held_positions(self, prep: Prepared, side0, last0, approach, extra, sides=None):
        """Held qpos (n, nheld) and the final (side, last): motors as commanded, each backlash
        gap at the side its approach gives (``approach`` None: by each motor's last move;
        ``sides`` (n, 3): each configuration's side as given, -1 the carriage below its motor)."""
        z = prep.motors
        n = len(z)
        if sides is not None:
            side = np.asarray(sides, float).reshape(n, 3)
        elif approach is None:
            # the sides follow from the commands alone: the same for every machine of a batch (kept
            # for the last batch and start, read only)
            key = (tuple(np.asarray(last0, float).tolist()), tuple(np.asarray(side0, float).tolist()))
            hit = self._sides
            if hit is not None and hit[0] is prep and hit[1] == key:
                side = hit[2]
            else:
                side = _sides_by_motion(z, last0, side0)
                side.setflags(write=False)
                self._sides = (prep, key, side)
        else:
            if approach not in (1, -1):
                raise SimInputError(f"approach must be None, +1 or -1, got {approach!r}")
            side = np.full((n, 3), -float(approach))
        held = prep.guess[:, self.layout.held_q]  # (a fancy index: a copy)
        col = self._held_col
        for i, (qa, _, _) in self.layout.backlash.items():
            held[:, col[qa]] = side[:, i] * self.half[i] + extra[:, i]
        last = z[-1].copy() if n else np.asarray(last0, float)
        fin = side[-1].copy() if n else np.asarray(side0, float)
        return held, fin, last

    def measure(self, prep: Prepared, *, rng=None, random: bool = True, approach=None, side=(-1.0, -1.0, -1.0),
                last=(0.0, 0.0, 0.0), tol: float = 1e-12, max_iter: int = 25, tip_force=None, time=None,
                sides=None, distance=None):
        """Quasi-static measurements of the loaded machine at ``prep``'s configurations.

        ``time`` (s, a number or one per configuration; default 0): when each configuration is
        measured, for the drift of the loaded temperature field. ``sides`` (n, 3): each
        configuration's backlash side as given (:meth:`held_positions`; the probe's batched
        touches, whose configurations are not visited in their order of motion). ``distance``
        ``(geom, geoms (n,))``: also ``mujoco.mj_geomDistance`` (distmax 1 m) between ``geom`` and
        each configuration's ``geoms[k]`` there (arrays key ``distance``; the probe's trigger).

        Returns ``(arrays, side, last)``: arrays ``sensordata`` (n, nsensordata), ``pivots``
        (n, 3, 3), ``balls`` (n, nballs, 3), ``residual`` (n,), ``iterations`` (n,) (the elastic
        frame's also ``force_residual`` (n,) N and ``step`` (n,), its equilibrium's diagnostics,
        and ``qpos`` (n, nq)); the backlash side and last command for the next batch.
        ``tip_force`` (3,) or (n, 3) N at the tip (the elastic frame's load; a rigid frame
        carries it without deforming).
        """
        import mujoco

        m, d, lay = self.model, self.data, self.layout
        ids = self.template.ids
        n = len(prep.motors)
        pert = self.loaded
        rand = [i for i in pert.injections if i.has_random] if (random and pert is not None) else []
        extra, site_writes, generic = _random_plan(m, rand, rng, n, ids["site"])
        held, side, last = self.held_positions(prep, side, last, approach, extra, sides)
        nh = len(lay.held_q)
        start = prep.guess.copy()
        start[:, :nh] = held
        ok = prep.ok.tolist()
        has = prep.has_start.tolist()
        sens = np.empty((n, m.nsensordata))
        sxa = np.empty((n, m.nsite, 3))
        gxa = np.empty((n, m.ngeom, 3))
        res, its = np.empty(n), np.empty(n, dtype=int)
        q, dq = d.qpos, np.zeros(m.nv)
        sp, sd, sxp, gxp = m.site_pos, d.sensordata, d.site_xpos, d.geom_xpos
        base = {k: getattr(m, k).copy() for k in ("site_pos", "site_quat", "geom_pos", "geom_quat",
                                                   "body_pos", "body_quat", "jnt_axis")} if generic else None
        site_base = [(sid, sp[sid].copy()) for sid, _ in site_writes]
        if site_writes:  # every configuration's random site positions in one write (put into the flat field)
            site_flat = sp.reshape(-1)
            if not np.shares_memory(site_flat, sp):
                raise SimError("the model's site_pos is not one contiguous block")
            site_idx = (np.array([sid for sid, _ in site_writes])[:, None] * 3 + np.arange(3)).ravel()
            site_rows = np.stack([arr for _, arr in site_writes], axis=1).reshape(n, -1)
        sensor_pos = mujoco.mj_sensorPos
        elastic = lay.elastic is not None
        work = (EquilibriumWork if elastic else _Work)(m, d, lay, tol, max_iter, dq)
        forces = _check_tip_force(tip_force, n)
        forces = forces if elastic else None  # a rigid frame carries it without deforming
        diag = np.empty((n, 2)) if elastic else None
        qpos = np.empty((n, m.nq)) if elastic else None
        times = check_times(time, n)
        plan = None if self.temperature is None else thermal_plan(
            m, ids, self.template.geometry, self.temperature, prep.motors, prep.guess[:, lay.frame_q:lay.frame_q + 3],
            times)
        hook = None if self.components is None else ComponentHook(self.components, m, d, lay, ids, prep.motors)
        if distance is not None:
            geom_distance, dist_geom, dist_to = mujoco.mj_geomDistance, int(distance[0]), list(map(int, distance[1]))
            dist = np.empty(n)
        d.qvel[:] = 0.0
        try:
            for k in range(n):
                if site_writes:
                    site_flat.put(site_idx, site_rows[k])
                if generic:
                    for inj, block in generic:
                        if inj.source != "em":
                            _field_edit(m, ids, inj, {p: v[k] for p, v in block.items()})
                if plan is not None:
                    plan.write(m, k)
                if ok[k]:
                    q[:] = start[k]
                else:  # no nominal start: from the state before, held DOFs as commanded
                    q[:nh] = held[k]
                if forces is not None:
                    work.force = forces[k]
                if hook is None:
                    res[k], its[k] = work.solve(prep.njinv[k], has[k])
                else:  # the real guides, joints and lasers (sim.components): the per-configuration hook
                    hook.before(k)
                    res[k], its[k] = hook.solve(work, prep.njinv[k], has[k])
                if elastic:
                    diag[k] = work.last["force_residual"], work.last["step"]
                    qpos[k] = q
                sensor_pos(m, d)
                if distance is not None:
                    dist[k] = geom_distance(m, d, dist_geom, dist_to[k], 1.0, None)
                sens[k] = sd  # row copies (setitem: less per-call cost than np.copyto)
                sxa[k] = sxp
                gxa[k] = gxp
                if hook is not None:  # undone in the reverse order of the edits: the hook's, then the field's
                    hook.after(sens[k])
                if plan is not None:
                    plan.restore(m)
                if generic:
                    for name, arr in base.items():
                        getattr(m, name)[:] = arr
        finally:
            if hook is not None and hook.base_piv is not None:  # an exception inside a configuration
                hook.after(np.zeros(m.nsensordata))
            if plan is not None:
                plan.restore(m)
            if base is not None:
                for name, arr in base.items():
                    getattr(m, name)[:] = arr
            for sid, arr in site_base:
                sp[sid] = arr
        gids = np.array(list(lay.balls.values()), dtype=int)
        out = {"sensordata": sens, "pivots": sxa[:, lay.pivot_sites], "balls": gxa[:, gids], "residual": res,
               "iterations": its}
        if elastic:
            out.update(force_residual=diag[:, 0], step=diag[:, 1], qpos=qpos)
        if distance is not None:
            out["distance"] = dist
        return out, side, last


def _sides_by_motion(z, last0, side0) -> np.ndarray:
    """Each configuration's backlash side (n, 3) from each motor's last move (from ``last0``; none
    yet: ``side0``)."""
    n = len(z)
    step = np.sign(np.diff(np.concatenate([np.asarray(last0, float)[None], z]), axis=0))
    idx = np.where(step != 0, np.arange(n)[:, None], -1)
    idx = np.maximum.accumulate(idx, axis=0) if n else idx
    cols = np.arange(3)[None, :]
    return np.where(idx >= 0, -step[np.maximum(idx, 0), cols], np.asarray(side0, float)[None, :])


def _check_tip_force(tip_force, n: int):
    """``tip_force`` (3,) or (n, 3) N, finite, as (n, 3); None stays None."""
    if tip_force is None:
        return None
    try:
        f = np.asarray(tip_force, dtype=float)
    except (TypeError, ValueError):
        raise SimInputError(f"tip_force must be numbers, (3,) or ({n}, 3) N, got {tip_force!r}") from None
    if f.shape not in ((3,), (n, 3)) or not np.all(np.isfinite(f)):
        raise SimInputError(f"tip_force must be finite with shape (3,) or ({n}, 3) N, got shape {f.shape}")
    return np.broadcast_to(f, (n, 3))


def _random_plan(m, rand, rng, n, site_ids=None):
    """One draw of the random parts for ``n`` configurations, as the reference draws them (per
    configuration, injection by injection, parameter by parameter: one ``standard_normal``
    block in that order). Returns the backlash extras (n, 3), the site writes ``[(site id,
    (n, 3) positions)]`` when every random part adds to a site position, else the per-injection
    blocks ``[(injection, {parameter: (n, ...) values})]`` for the general edits."""
    extra = np.zeros((n, 3))
    if not rand:
        return extra, [], []
    sizes = [sum(v.size for v in i.random.values()) for i in rand]
    draws = rng.standard_normal((n, sum(sizes)))
    col, blocks = 0, []
    for inj, size in zip(rand, sizes):
        block = {}
        for k, v in inj.random.items():
            w = v.size
            block[k] = draws[:, col:col + w].reshape((n,) + v.shape) * v
            col += w
        blocks.append((inj, block))
        if inj.source == "em":
            extra[:, LEGS.index(inj.leg)] += block["gap"]
    if not all(i.source in ADDITIVE_RANDOM or i.source == "em" for i, _ in blocks):
        return extra, [], blocks
    pos = {}
    for inj, block in blocks:
        if inj.source == "em":
            continue
        pattern, par, comps = ADDITIVE_RANDOM[inj.source]
        name = pattern.format(leg=inj.leg)
        sid = site_ids[name] if site_ids is not None else m.site(name).id
        cur = pos.setdefault(sid, np.broadcast_to(m.site_pos[sid], (n, 3)).copy())
        vals = block[par].reshape(n, -1)
        for c, comp in enumerate(comps):
            cur[:, comp] = cur[:, comp] + vals[:, c]
    return extra, list(pos.items()), []
