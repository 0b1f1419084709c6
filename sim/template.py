"""The compiled templates of the virtual machine: one model per (geometry, settings, structure).

A :class:`Template` is the machine compiled once; the *structure* is the set of legs that carry
a backlash joint (``em``), the only edit that changes the kinematic tree. The template keeps
the editable fields as compiled (:data:`EDITABLE_FIELDS`, restored before every machine is
loaded), the addresses every machine shares (:class:`Layout`), and, per set of motor commands,
what every machine shares there (:meth:`Template.prepare`: the batched start and the nominal
constraint Jacobian's inverse). :func:`template` caches them per process by the geometry's
content. ``record=True`` adds the sensors a dynamic run records through ``mujoco.rollout``.
The engine that loads machines into a template and solves their configurations is
:mod:`sim.engine`.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import weakref

import numpy as np

from kinematics import LEGS, Geometry, forward

from . import edits
from .exceptions import SimError
from .mjcf import ModelSettings, rotation_to_quat

__all__ = ["Template", "Layout", "Prepared", "template", "structure_of", "share_spec", "EDITABLE_FIELDS",
           "RECORDING_PREFIX"]

EDITABLE_FIELDS = ("site_pos", "site_quat", "geom_pos", "geom_quat", "body_pos", "body_quat", "jnt_axis",
                   "jnt_range", "jnt_limited", "jnt_solref", "jnt_solimp", "sensor_noise")
# random parts that are a plain addition to one site's position (vectorised per batch):
# source -> (site name pattern, components of site_pos the parameter adds to)
_CACHE_SIZE = 16


def structure_of(perturbation) -> tuple:
    """The legs (indices, sorted) on which ``perturbation`` adds a backlash joint."""
    return tuple(sorted({LEGS.index(i.leg) for i in perturbation.injections if i.source == "em"}))


_KEYS: "weakref.WeakKeyDictionary[Geometry, str]" = weakref.WeakKeyDictionary()


def _geometry_key(geometry: Geometry) -> str:
    """The geometry's content (its machine file): equal geometries share templates, also in a
    worker that received a pickled copy."""
    key = _KEYS.get(geometry)
    if key is None:
        key = _KEYS[geometry] = geometry.to_toml()
    return key


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """Addresses of one compiled structure: the same for every machine loaded into it."""

    nq: int
    nv: int
    motor_q: np.ndarray  # (3,) qpos addresses of the motor slides
    backlash: dict  # leg index -> (qpos address, dof address, joint id)
    held_q: np.ndarray  # qpos addresses of the held DOFs (motors, then backlash), contiguous first
    free: slice  # the free DOFs (frame, runner slides): the tail of qvel
    frame_q: int
    slide_q: np.ndarray
    l_home: np.ndarray
    site1: np.ndarray  # connect site1 ids (runner_pivot_i), legs a, b, c
    site2: np.ndarray  # connect site2 ids (pivot_i)
    pair: np.ndarray  # (6,) site1 then site2: one gather gives both ends of the three loops
    enc: np.ndarray  # sensordata addresses
    las: np.ndarray
    tip_sensor: int
    pivot_sites: np.ndarray
    balls: dict  # geom name -> id
    scale: np.ndarray  # |motor direction|: motor coordinate -> slide position
    elastic: object = None  # sim.equilibrium.ElasticLayout of the elastic frame (None: rigid)


def _layout(m, geometry, bearings=None) -> Layout:
    import mujoco

    from .elastic import elastic_legs
    from .equilibrium import elastic_layout, is_elastic

    motor_q = np.array([m.joint(f"motor_{l}").qposadr[0] for l in LEGS])
    backlash = {}
    for i, l in enumerate(LEGS):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"backlash_{l}")
        if jid >= 0:
            backlash[i] = (int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid]), int(jid))
    held_v = sorted([int(m.joint(f"motor_{l}").dofadr[0]) for l in LEGS] + [v for _, v, _ in backlash.values()])
    if held_v != list(range(len(held_v))):
        raise SimError("the held DOFs (motors, backlash) must come first in the model's tree")
    held_q = np.array(sorted(list(motor_q) + [q for q, _, _ in backlash.values()]))
    sd = lambda n: int(m.sensor_adr[m.sensor(n).id])  # noqa: E731
    eq = [k for k in range(m.neq) if m.eq_type[k] == mujoco.mjtEq.mjEQ_CONNECT]
    if len(eq) != 3 or any(m.eq_objtype[k] != mujoco.mjtObj.mjOBJ_SITE for k in eq):
        raise SimError("expected three site-based connect equalities (the spherical joints)")
    return Layout(
        nq=m.nq, nv=m.nv, motor_q=motor_q, backlash=backlash, held_q=held_q, free=slice(len(held_v), m.nv),
        frame_q=int(m.joint("frame").qposadr[0]),
        slide_q=np.array([m.joint(f"slide_{l}").qposadr[0] for l in LEGS]),
        l_home=np.array([m.body(f"runner_{l}").pos[2] for l in LEGS]),
        site1=np.array([m.eq_obj1id[k] for k in eq]), site2=np.array([m.eq_obj2id[k] for k in eq]),
        pair=np.array([m.eq_obj1id[k] for k in eq] + [m.eq_obj2id[k] for k in eq]),
        enc=np.array([sd(f"encoder_{l}") for l in LEGS]), las=np.array([sd(f"laser_{l}") for l in LEGS]),
        tip_sensor=sd("tip"), pivot_sites=np.array([m.site(f"pivot_{l}").id for l in LEGS]),
        balls={m.geom(i).name: i for i in range(m.ngeom) if m.geom(i).name.startswith("ball_")},
        scale=np.linalg.norm(geometry.motor_direction, axis=-1),
        elastic=elastic_layout(m, len(held_v), elastic_legs(geometry, bearings=bearings,
                                                            gravity=tuple(m.opt.gravity))) if is_elastic(m) else None)


def _check_rows(m) -> None:
    """The first 9 constraint rows are the three connects' (x, y, z), in equality order: the
    Jacobian rows the solve reads."""
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_fwdPosition(m, d)
    eq = [k for k in range(m.neq) if m.eq_type[k] == mujoco.mjtEq.mjEQ_CONNECT]
    if (d.nefc < 9 or np.any(d.efc_type[:9] != mujoco.mjtConstraint.mjCNSTR_EQUALITY)
            or d.efc_id[:9].tolist() != [k for k in eq for _ in range(3)]):
        raise SimError("the first constraint rows are not the three connects")


@dataclasses.dataclass(frozen=True, eq=False)
class Prepared:
    """What every machine shares at a batch of motor commands (n configurations).

    motors (n, 3) m; guess (n, nq) initial qpos (held DOFs at the commands, backlash 0); ok
    (n,) where the nominal mechanism has a solution (elsewhere the previous state is the
    start); njinv (n, nfree, nfree) minus the inverse of the nominal free-DOF constraint
    Jacobian there (zeros where there is none).
    """

    motors: np.ndarray
    guess: np.ndarray
    ok: np.ndarray
    njinv: np.ndarray

    @functools.cached_property
    def has_start(self) -> np.ndarray:
        """(n,) where a start Jacobian exists."""
        return np.any(self.njinv != 0, axis=(1, 2))


class Template:
    """The machine of one geometry, settings and structure, compiled once (see the module doc)."""

    def __init__(self, geometry: Geometry, settings: ModelSettings | None, structure: tuple, spec=None,
                 record: bool = False, frame: str = "rigid", bearings: bool | None = None):
        from .machine import apply_settings, frame_variant, machine_spec

        self.geometry, self.settings, self.structure = geometry, settings, tuple(structure)
        self.record = bool(record)
        self.frame = frame
        self.bearings = (geometry.physics.bearings.enabled if bearings is None else bool(bearings)) and \
            frame == "elastic"
        s = (machine_spec(geometry, frame, self.bearings) if spec is None
             else frame_variant(spec, frame, self.bearings)).copy()
        for i in self.structure:
            edits.motor_backlash(s, LEGS[i], 0.0)
        if record:
            _add_recording_sensors(s)
        self.model = s.compile()
        if settings is not None:
            apply_settings(self.model, settings)
        for name in ("site_sameframe", "geom_sameframe"):
            getattr(self.model, name)[:] = 0
        self.fields = {k: getattr(self.model, k).copy() for k in EDITABLE_FIELDS}
        self.layout = _layout(self.model, geometry, self.bearings)
        _check_rows(self.model)
        self.ids = edits.element_ids(self.model)
        self._prepared: collections.OrderedDict = collections.OrderedDict()
        self._data = None

    def prepare(self, motors: np.ndarray) -> Prepared:
        """The shared start of every machine at ``motors`` (n, 3) m (cached per template)."""
        z = np.ascontiguousarray(motors, dtype=float)
        key = z.tobytes()
        hit = self._prepared.get(key)
        if hit is not None:
            self._prepared.move_to_end(key)
            return hit
        pose = forward(self.geometry, z, strict=False, check_limits=False)
        out = self._prepare(z, pose.tip, pose.rotation, pose.lengths, np.asarray(pose.ok, bool))
        self._prepared[key] = out
        if len(self._prepared) > 8:
            self._prepared.popitem(last=False)
        return out

    def prepare_groups(self, motors: np.ndarray, groups=None, keep=None) -> Prepared:
        """:meth:`prepare` of several batches at once, bit for bit: row k of the result is the row
        of ``prepare(motors[groups == groups[k]])`` that motor row k became (each group's nominal
        forward as its own call,
        :func:`kinematics.mechanism.forward_groups`; None: every row alone), only the rows ``keep``
        (an index array; None: all); not cached. For a rigid frame only."""
        from kinematics.mechanism import forward_groups

        if self.layout.elastic is not None:
            raise SimError("prepare_groups is for the rigid frame")
        z = np.ascontiguousarray(motors, dtype=float)
        tip, _, lengths, rotation, ok = forward_groups(self.geometry, z, groups)
        if keep is not None:
            z, tip, lengths, rotation, ok = z[keep], tip[keep], lengths[keep], rotation[keep], ok[keep]
        return self._prepare(z, tip, rotation, lengths, ok)

    def _prepare(self, z, tip, rotation, lengths, ok) -> Prepared:
        import mujoco

        m, lay = self.model, self.layout
        if self._data is None:
            self._data = mujoco.MjData(m)
            mujoco.mj_resetDataKeyframe(m, self._data, m.key("home").id)
        d = self._data
        n = len(z)
        guess = np.tile(d.qpos, (n, 1))
        guess[:, lay.held_q] = 0.0
        guess[:, lay.motor_q] = z * lay.scale
        f = lay.frame_q
        idx = np.flatnonzero(ok)
        guess[idx, f:f + 3] = tip[idx]
        guess[idx, f + 3:f + 7] = _quaternions(rotation[idx])
        guess[np.ix_(idx, lay.slide_q)] = (lengths - lay.l_home)[idx]
        nf = lay.nv - lay.free.start
        jac = np.empty((n, 9, nf))
        kin, com, make = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_makeConstraint
        q = d.qpos
        for k in range(n):
            q[:] = guess[k]
            kin(m, d)
            com(m, d)
            make(m, d)
            jac[k] = d.efc_J[:9 * m.nv].reshape(9, m.nv)[:, lay.free]
        if lay.elastic is not None:  # the elastic frame: the KKT matrices of its equilibrium
            from .equilibrium import prepare

            jinv = prepare(lay, jac, guess[:, lay.slide_q], ok)
        else:
            jinv = np.zeros((n, nf, nf))
            good = ok & np.all(np.isfinite(jac), axis=(1, 2))
            if good.any():
                with np.errstate(all="ignore"):
                    jinv[good] = -_batched_inverse(jac[good])
            jinv[~np.all(np.isfinite(jinv), axis=(1, 2))] = 0.0
        return Prepared(motors=z.copy(), guess=guess, ok=ok, njinv=jinv)


def _quaternions(rotation) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of rotation matrices (n, 3, 3) (as
    :func:`sim.mjcf.rotation_to_quat`, batched; rotations by more than ~120 deg one by one)."""
    r = np.asarray(rotation, float)
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    w = 0.5 * np.sqrt(np.maximum(1.0 + tr, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.stack([w, (r[:, 2, 1] - r[:, 1, 2]) / (4 * w), (r[:, 0, 2] - r[:, 2, 0]) / (4 * w),
                      (r[:, 1, 0] - r[:, 0, 1]) / (4 * w)], axis=-1)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for k in np.flatnonzero(~(tr > -0.5)):
        q[k] = rotation_to_quat(r[k])
    return q


def _batched_inverse(jac) -> np.ndarray:
    try:
        return np.linalg.inv(jac)
    except np.linalg.LinAlgError:  # one is singular: each on its own
        return np.stack([_inverse(j) for j in jac])


_TEMPLATES: collections.OrderedDict = collections.OrderedDict()
_SPEC_TEMPLATES: collections.OrderedDict = collections.OrderedDict()  # shared specs: (spec, template)
_SHARED_SPECS: "weakref.WeakSet" = weakref.WeakSet()  # the library's own specs, never edited (share_spec)


def share_spec(spec):
    """Mark ``spec``, a spec the library made and never edits again (the probe's cached scene,
    :mod:`sim.probing`), as one whose templates :func:`template` caches by its identity;
    returns it. A caller's spec is not marked: its templates compile afresh, edits and all."""
    _SHARED_SPECS.add(spec)
    return spec


RECORDING_PREFIX = "record_"


def _add_recording_sensors(spec) -> None:
    """Sensors that record what a dynamic run logs per step, so that ``mujoco.rollout`` records it:
    every body's frame position and orientation (``record_pos_<body>``, ``record_quat_<body>``,
    world frame) and both ends of every site-based equality (``record_end1_<k>``,
    ``record_end2_<k>``). Sensors do not change the physics."""
    import mujoco

    for b in spec.bodies[1:]:
        for kind, t in (("pos", mujoco.mjtSensor.mjSENS_FRAMEPOS), ("quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT)):
            spec.add_sensor(name=f"{RECORDING_PREFIX}{kind}_{b.name}", type=t, objtype=mujoco.mjtObj.mjOBJ_XBODY,
                            objname=b.name)
    for k, eq in enumerate(spec.equalities):
        for end, name in (("end1", eq.name1), ("end2", eq.name2)):
            spec.add_sensor(name=f"{RECORDING_PREFIX}{end}_{k}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=name)


def template(geometry: Geometry, structure: tuple = (), settings: ModelSettings | None = None, spec=None,
             record: bool = False, frame: str = "rigid", bearings: bool | None = None) -> Template:
    """The cached :class:`Template` (per process, by the geometry's content, settings, structure,
    ``record`` (the model with the recording sensors of dynamic runs), ``frame`` ("rigid" or
    "elastic", :func:`sim.machine.machine_spec`) and ``bearings`` (None: the machine file's)).

    ``spec`` (an explicit starting model) compiles afresh, unless the library marked it as its
    own (:func:`share_spec`, the probe's cached scene): then cached by that object's identity.
    """
    if spec is not None:
        if spec not in _SHARED_SPECS:  # a caller's spec may have been edited since: compiled as it is now
            return Template(geometry, settings, structure, spec=spec, record=record, frame=frame, bearings=bearings)
        key = (id(spec), _geometry_key(geometry), settings, tuple(structure), bool(record), frame, bearings)
        hit = _SPEC_TEMPLATES.get(key)
        if hit is not None and hit[0] is spec:
            _SPEC_TEMPLATES.move_to_end(key)
            return hit[1]
        t = Template(geometry, settings, structure, spec=spec, record=record, frame=frame, bearings=bearings)
        _SPEC_TEMPLATES[key] = (spec, t)
        if len(_SPEC_TEMPLATES) > _CACHE_SIZE:
            _SPEC_TEMPLATES.popitem(last=False)
        return t
    on = geometry.physics.bearings.enabled if bearings is None else bool(bearings)
    key = (_geometry_key(geometry), settings, tuple(structure), bool(record), frame, on and frame == "elastic")
    t = _TEMPLATES.get(key)
    if t is None:
        t = _TEMPLATES[key] = Template(geometry, settings, structure, record=record, frame=frame, bearings=bearings)
        if len(_TEMPLATES) > _CACHE_SIZE:
            _TEMPLATES.popitem(last=False)
    else:
        _TEMPLATES.move_to_end(key)
    return t


def _inverse(jac) -> np.ndarray:
    try:
        return np.linalg.inv(jac)
    except np.linalg.LinAlgError:  # singular here: the least-squares step, as the reference takes
        return np.linalg.pinv(jac)


