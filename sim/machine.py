"""The virtual machine: a (perturbed) MuJoCo model of the micro-CMM and its quasi-static truth.

:class:`VirtualMachine` takes the model compiled once per structure from the generated MJCF
(:func:`sim.engine.template`), writes a :class:`~sim.perturb.Perturbation`'s systematic
parts into a copy of its fields (:meth:`sim.engine.Engine.load`), and measures batches of
motor configurations quasi-statically: the motor (and backlash) DOFs are held at the
commanded values and the state is projected onto the constraint manifold by Newton's
method on the loop residual (:func:`sim.engine.solve_projection`), to at most ``tol``
(1e-12 m by default, typically ~1e-16 m). This is the geometric truth of the perturbed
machine, free of the soft constraints' compliance and of the servos' sag; dynamic runs
(:mod:`sim.dynamics`) are a different thing. The implementation before the engine is kept
as :class:`sim.reference.ReferenceMachine`, the reference the engine is tested against.
"""

from __future__ import annotations

import dataclasses
import functools
import weakref

import numpy as np

from kinematics import LEGS, Geometry, forward, lengths_from_lasers, load_geometry, measure

from .exceptions import SimError, SimInputError
from .mjcf import MACHINE_XML, ModelSettings, machine_xml, rotation_to_quat
from .stl import mesh_assets
from .perturb import Perturbation

__all__ = ["QuasiStatic", "VirtualMachine", "apply_settings", "machine_spec", "frame_variant", "quasi_static",
           "check_readings",
           "measure_perturbed",
           "INTEGRATORS"]

INTEGRATORS = {"Euler": 0, "RK4": 1, "implicit": 2, "implicitfast": 3, "discrete": 4}


@dataclasses.dataclass(frozen=True, eq=False)
class QuasiStatic:
    """Quasi-static measurements of a batch of configurations (SI; batch first).

    Attributes
    ----------
    motors : (n, 3) m        commanded motor coordinates
    encoders : (n, 3) m      encoder readings (the motor slides)
    lasers : (n, 3) m        laser readings r_i (with the random parts, if drawn)
    tip_true : (n, 3) m      the probe ball centre (site ``tip``)
    pivots_true : (n, 3, 3) m  spherical-joint centres (sites ``pivot_i``)
    residual : (n,) m        largest connect-constraint violation after the projection
    iterations : (n,) int    Newton iterations used
    balls : {name: (n, 3) m} centres of the machine's reference balls (geoms ``ball_m_i`` on
                             the motor brackets, ``ball_s_i`` on the runner blocks, §5.4)
    """

    motors: np.ndarray
    encoders: np.ndarray
    lasers: np.ndarray
    tip_true: np.ndarray
    pivots_true: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    balls: dict = dataclasses.field(default_factory=dict)

    @property
    def max_residual(self) -> float:
        return float(np.max(self.residual)) if self.residual.size else 0.0

    def estimate(self, geometry: Geometry, mode: str = "encoder"):
        """The micro-CMM's measurement: ``kinematics.measure`` with ``geometry`` (the nominal
        machine, or a calibrated one) applied to these sensor readings -> ``Measurement``."""
        return measure(geometry, self.encoders, lengths_from_lasers(geometry, self.lasers), mode=mode)

    def estimation_error(self, geometry: Geometry, mode: str = "encoder") -> np.ndarray:
        """|estimate - tip_true| (n,) m."""
        return np.linalg.norm(self.estimate(geometry, mode).tip - self.tip_true, axis=-1)


_SPECS: "weakref.WeakKeyDictionary[Geometry, dict]" = weakref.WeakKeyDictionary()


def machine_spec(geometry: Geometry, frame: str = "rigid", bearings: bool | None = None):
    """The unperturbed ``MjSpec`` of ``geometry`` (cached; callers copy it).

    ``frame="elastic"``: the physical machine, as the MJCF file (:mod:`sim.elastic`: the legs on
    their hinges); its bearing slides as ``bearings`` says (None: the machine file's
    ``bearings.enabled``, False: none, rigid bearings as the closed form of the tripod assumes).
    ``frame="rigid"`` (the default): the same model without the hinge and bearing joints (the
    legs welded to the hub, the geometric model's machine, as the twin was before the elastic
    frame).

    The base is the committed ``models/tetracmm/tetracmm.xml`` when it is what the generator
    writes for this geometry (the nominal machine: its absolute mesh directory lets the recorded
    XML compile from anywhere); otherwise the MJCF and meshes generated from the geometry in
    memory (a ``--config`` machine file, e.g. a calibrated one).
    """
    import mujoco

    from .elastic import FRAMES

    if frame not in FRAMES:
        raise SimInputError(f"frame must be one of {FRAMES}, got {frame!r}")
    specs = _SPECS.setdefault(geometry, {})
    if "file" not in specs:
        xml = machine_xml(geometry)
        if MACHINE_XML.exists() and xml == MACHINE_XML.read_text():
            spec = mujoco.MjSpec.from_file(str(MACHINE_XML))
            spec.meshdir = str((MACHINE_XML.parent / spec.meshdir).resolve())
        else:
            assets = mesh_assets(geometry)  # sim.mjcf.meshes' STL bytes, without importing trimesh
            spec = mujoco.MjSpec.from_string(xml, assets=assets)
            spec.meshdir = ""
        specs["file"] = spec
    on = geometry.physics.bearings.enabled if bearings is None else bool(bearings)
    key = (frame, on and frame == "elastic")
    spec = specs.get(key)
    if spec is None:
        spec = specs[key] = frame_variant(specs["file"], frame, key[1])
    return spec


def frame_variant(spec, frame: str, bearings: bool):
    """A copy of an elastic machine's ``spec`` as ``frame`` ("rigid": without the hinge and bearing
    joints; "elastic": without the bearing slides unless ``bearings``). A spec without hinges is
    only a rigid frame."""
    from .elastic import BEARING_JOINTS, BEND_JOINTS, FRAMES, HINGE_AXES

    if frame not in FRAMES:
        raise SimInputError(f"frame must be one of {FRAMES}, got {frame!r}")
    out = spec.copy()
    if frame == "elastic" and out.joint(BEND_JOINTS.format(leg="a", axis="x")) is None:
        raise SimInputError("frame='elastic' needs a model with the legs' hinges (the generated MJCF); "
                            "this one has the rigid frame")
    drop = [BEND_JOINTS] * (frame == "rigid") + [BEARING_JOINTS] * (frame == "rigid" or not bearings)
    for pattern in drop:
        for leg in LEGS:
            for axis, _, _ in HINGE_AXES:
                j = out.joint(pattern.format(leg=leg, axis=axis))
                if j is not None:
                    out.delete(j)
    return out


def apply_settings(model, settings: ModelSettings) -> None:
    """Write ``settings`` into a compiled model (timestep, integrator, loops, servos, armature)."""
    import mujoco

    if settings.integrator not in INTEGRATORS:
        raise SimInputError(f"integrator must be one of {sorted(INTEGRATORS)}, got {settings.integrator!r}")
    if not settings.timestep > 0:
        raise SimInputError(f"timestep must be > 0, got {settings.timestep}")
    for name in ("runner_frictionloss", "runner_damping", "servo_mass", "frame_frictionloss", "frame_damping",
                 "structural_damping"):
        v = getattr(settings, name)
        if not (np.isfinite(v) and v >= 0):
            raise SimInputError(f"{name} must be >= 0, got {v}")
    if not (np.isfinite(settings.solver_tolerance) and 0 <= settings.solver_tolerance < 1):
        raise SimInputError(f"solver_tolerance must be in [0, 1), got {settings.solver_tolerance}")
    model.opt.timestep = settings.timestep
    model.opt.tolerance = settings.solver_tolerance
    model.opt.integrator = INTEGRATORS[settings.integrator]
    model.opt.gravity[:] = (0.0, 0.0, settings.gravity)
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_CONNECT:
            model.eq_solref[i] = settings.eq_solref
            model.eq_solimp[i] = settings.eq_solimp
    for leg in LEGS:
        a = model.actuator(f"motor_{leg}")
        a.gainprm[0] = settings.motor_kp
        a.biasprm[1] = -settings.motor_kp
        a.biasprm[2] = -settings.motor_kv
        model.dof_armature[model.joint(f"motor_{leg}").dofadr[0]] = settings.armature
        if settings.feedforward:
            model.actuator_ctrllimited[a.id] = 0
        dof = model.joint(f"slide_{leg}").dofadr[0]
        model.dof_frictionloss[dof] = settings.runner_frictionloss
        model.dof_damping[dof] = settings.runner_damping
        model.dof_solref[dof] = settings.friction_solref
        model.dof_solimp[dof] = settings.friction_solimp
    rot = model.joint("frame").dofadr[0] + np.arange(3, 6)  # the free joint's rotational DOFs
    model.dof_frictionloss[rot] = settings.frame_frictionloss
    model.dof_damping[rot] = settings.frame_damping
    model.dof_solref[rot] = settings.friction_solref
    model.dof_solimp[rot] = settings.friction_solimp


class VirtualMachine:
    """A virtual micro-CMM: the compiled (perturbed) model, its state and its sensors.

    Parameters
    ----------
    geometry : Geometry, optional
        The nominal machine the model was generated from (``models/machine.toml``). It
        converts commands to slide positions and gives the initial guess of a projection.
    perturbation : Perturbation, optional
        Errors written into the model's fields (none by default).
    settings : ModelSettings, optional
        Physics settings written into the compiled model (the MJCF's defaults otherwise).
    spec : mujoco.MjSpec, optional
        The model to start from (default: :func:`machine_spec` of ``geometry``, the committed
        ``models/tetracmm/tetracmm.xml`` for the nominal machine); not modified.
    seed : int
        Seed of the random parts (laser noise, run-out, repeatability) of measurements.
    frame : "rigid" (default) or "elastic"
        The rigid frame (the legs welded to the hub: the geometric model's machine, whose
        quasi-static truth is the loop closure) or the physical machine's elastic frame (the legs
        on their hinges, :mod:`sim.elastic`: the truth is the static equilibrium under gravity and
        a tip force, :mod:`sim.equilibrium`). Dynamic runs take either (the elastic frame's
        springs follow the runners step by step, :class:`sim.dynamics.FrameSprings`).
    bearings : bool, optional
        The elastic frame's bearing slides (runner block and spherical joint in series, the
        machine file's stiffness); None: as the machine file's ``bearings.enabled`` says.
    temperature : kinematics.TemperatureField, optional
        The machine's temperature field (K above the machine file's reference temperature;
        None: at the reference): every part expands by alpha L dT at its temperature, written
        into the model per configuration (:mod:`sim.thermal`; quasi-static measurements, either
        frame: on the elastic one the hinge springs follow the free length the expansion changes).

    Attributes
    ----------
    model, data : this machine's model (a copy of the template's, edited) and its data.
    spec, xml : the perturbation applied to a copy of the spec and its ``to_xml()``, made on
        first use (the record of the machine; the model is not compiled from it).
    """

    def __init__(self, geometry: Geometry | None = None, perturbation: Perturbation | None = None, *,
                 settings: ModelSettings | None = None, spec=None, seed: int = 0, frame: str = "rigid",
                 bearings: bool | None = None, temperature=None):
        from .engine import Engine, structure_of, template
        from .thermal import check_temperature

        self.geometry = load_geometry() if geometry is None else geometry
        self.perturbation = Perturbation.none() if perturbation is None else perturbation
        self.settings = settings
        self._base_spec = spec
        self.frame, self._bearings = frame, bearings
        self.template = template(self.geometry, structure_of(self.perturbation), settings, spec=spec, frame=frame,
                                 bearings=bearings)
        self.temperature = check_temperature(temperature)
        self.engine = Engine(self.template)
        self.engine.load(self.perturbation, set_const=True, temperature=self.temperature)
        self.model, self.data = self.engine.model, self.engine.data
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self._index()
        self.reset()

    @functools.cached_property
    def recorder(self):
        """An engine of this machine whose model also has the recording sensors of dynamic runs
        (:func:`sim.engine.template` with ``record=True``): same physics, more sensors."""
        from .engine import Engine, structure_of, template

        engine = Engine(template(self.geometry, structure_of(self.perturbation), self.settings,
                                 spec=self._base_spec, record=True, frame=self.frame, bearings=self._bearings))
        engine.load(self.perturbation, set_const=True)
        return engine

    @functools.cached_property
    def spec(self):
        """The perturbation applied to a copy of the base spec (``MjSpec``)."""
        t = self.template
        base = (machine_spec(self.geometry, t.frame, t.bearings) if self._base_spec is None
                else frame_variant(self._base_spec, t.frame, t.bearings))
        return self.perturbation.apply(base)

    @property
    def elastic(self) -> bool:
        """Whether this machine has the elastic frame."""
        return self._layout.elastic is not None

    @functools.cached_property
    def xml(self) -> str:
        """``spec.to_xml()``: the machine's MJCF, compilable on its own."""
        return self.spec.to_xml()

    # ---- bookkeeping ----------------------------------------------------------------------
    def _index(self):
        lay = self.template.layout
        self._layout = lay
        self._motor_q = lay.motor_q
        self._backlash = {i: (q, v, float(self.engine.half[i])) for i, (q, v, _) in lay.backlash.items()}
        self._frame_q = lay.frame_q
        self._slide_q = lay.slide_q
        self._l_home = lay.l_home
        self._enc, self._las, self._tip_sensor = lay.enc, lay.las, lay.tip_sensor
        self._pivot_sites = lay.pivot_sites
        self._balls = dict(lay.balls)
        # motor coordinate z (pivot height) -> slide position: |direction| of the nominal path
        self._scale = lay.scale

    def reset(self) -> None:
        """Back to the ``home`` keyframe; the backlash gaps as after an upward approach."""
        import mujoco

        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key("home").id)
        self._last = np.zeros(3)
        self._side = -np.ones(3)  # -1: carriage lags below the motor (upward approach)

    @property
    def has_backlash(self) -> bool:
        """Whether a backlash joint is in the model (an ``em`` injection); the probing uses it."""
        return bool(self._backlash)

    def slide_positions(self, motors) -> np.ndarray:
        """Motor slide joint positions for motor coordinates ``motors`` (..., 3) m."""
        return np.asarray(motors, float) * self._scale

    def encoders_from_slides(self, q) -> np.ndarray:
        """Encoder readings (motor coordinates, m) from slide positions (..., 3) m."""
        return np.asarray(q, float) / self._scale

    # ---- projection ---------------------------------------------------------------------------
    def project(self, tol: float = 1e-12, max_iter: int = 25) -> tuple[float, int]:
        """Project the current state onto the constraint manifold, held DOFs fixed (Newton with
        the current Jacobian, :func:`sim.engine.solve_projection`); velocities are zeroed.
        Returns ``(residual m, iterations)``; raises :class:`~sim.exceptions.ProjectionFailed`
        if the residual stays above ``tol``."""
        from .engine import solve_projection
        from .equilibrium import EquilibriumWork

        lay = self._layout
        self.data.qvel[:] = 0.0
        nf = lay.nv - lay.free.start
        if lay.elastic is not None:  # the elastic frame: its static equilibrium
            return EquilibriumWork(self.model, self.data, lay, tol, max_iter).solve(np.zeros((nf + 9, nf + 9)), False)
        return solve_projection(self.model, self.data, lay, np.zeros((nf, nf)), tol, max_iter, np.zeros(lay.nv))

    def _initial_guess(self, z):
        """Free DOFs from the nominal mechanism (``kinematics.forward``), held DOFs as commanded."""
        pose = forward(self.geometry, z, strict=False, check_limits=False)
        q = self.data.qpos
        q[self._motor_q] = self.slide_positions(z)
        if pose.ok:
            q[self._frame_q:self._frame_q + 3] = pose.tip
            q[self._frame_q + 3:self._frame_q + 7] = rotation_to_quat(pose.rotation)
            q[self._slide_q] = pose.lengths - self._l_home

    # ---- measurement ----------------------------------------------------------------------------
    def measure(self, motors, *, random: bool = True, approach=None, tol: float = 1e-12,
                tip_force=None, time=None) -> QuasiStatic:
        """Quasi-static measurements at motor coordinates ``motors`` (n, 3) or (3,) m.

        Each configuration: hold the motors (and backlash gaps) as commanded, project onto the
        constraint manifold to ``tol``, read encoders, lasers, the true tip and the pivots.

        Parameters
        ----------
        random : bool
            Draw the perturbation's random parts (run-out, repeatability, laser noise) for
            each configuration from the machine's seeded generator. False: systematic only.
        tip_force : (3,) or (n, 3) N, optional
            A force on the probe tip (world; the elastic frame deflects under it, the rigid one
            does not).
        approach : None, +1 or -1
            Backlash side: None takes each motor's direction of motion from the previous
            configuration (the batch is visited in order); +1 / -1 forces an upward /
            downward approach for all.
        time : float or (n,) s, optional
            When each configuration is measured (the drift of the machine's temperature field;
            default 0).
        """
        z = np.asarray(motors, dtype=float)
        single = z.ndim == 1
        z = np.atleast_2d(z)
        if z.shape[-1] != 3 or z.ndim != 2 or not np.all(np.isfinite(z)):
            raise SimInputError(f"motors must be finite with shape (n, 3) or (3,), got {np.shape(motors)}")
        if approach not in (None, 1, -1):
            raise SimInputError(f"approach must be None, +1 or -1, got {approach!r}")
        prep = self.template.prepare(z)
        raw, self._side, self._last = self.engine.measure(prep, rng=self.rng, random=random, approach=approach,
                                                          side=self._side, last=self._last, tol=tol,
                                                          tip_force=tip_force, time=time)
        result = quasi_static(self._layout, z, raw)
        if single:
            result = QuasiStatic(**{f.name: getattr(result, f.name)[0] for f in dataclasses.fields(result)
                                    if f.name != "balls"}, balls={k: v[0] for k, v in result.balls.items()})
        return result


def check_readings(layout, motors, raw) -> np.ndarray:
    """The laser readings (n, 3) of the engine's raw arrays (``Engine.measure``), after the
    check every quasi-static configuration passes (:func:`quasi_static`): raises
    :class:`SimError` where a laser beam missed its reflector (a negative reading)."""
    las = raw["sensordata"][:, layout.las]
    bad = np.flatnonzero(np.any(las < 0, axis=1))
    if bad.size:
        k = int(bad[0])
        raise SimError(f"a laser beam missed its reflector at motors {np.asarray(motors)[k].tolist()} m "
                       f"(readings {las[k].tolist()})")
    return las


def quasi_static(layout, motors, raw) -> QuasiStatic:
    """A :class:`QuasiStatic` from the engine's raw arrays (``Engine.measure``); raises
    :class:`SimError` where a laser beam missed its reflector."""
    s = raw["sensordata"]
    las = check_readings(layout, motors, raw)
    balls = {name: raw["balls"][:, j] for j, name in enumerate(layout.balls)}
    return QuasiStatic(motors=motors, encoders=s[:, layout.enc] / layout.scale, lasers=las,
                       tip_true=s[:, layout.tip_sensor:layout.tip_sensor + 3], pivots_true=raw["pivots"],
                       residual=raw["residual"], iterations=raw["iterations"], balls=balls)


def measure_perturbed(geometry: Geometry, perturbation: Perturbation, motors, *, seed: int = 0,
                      random: bool = True, approach=None, tol: float = 1e-12, temperature=None,
                      time=None, frame: str = "rigid") -> QuasiStatic:
    """``VirtualMachine(geometry, perturbation, seed=seed, temperature=temperature, frame=frame).measure(motors,
    ..., time=time)`` on the process's shared engine of the perturbation's structure (no model
    copy, no ``MjData`` per machine): the path of the ensembles, the same numbers. ``motors`` (n, 3) m."""
    from .engine import Engine, structure_of, template

    z = np.atleast_2d(np.asarray(motors, dtype=float))
    if z.shape[-1] != 3 or z.ndim != 2 or not np.all(np.isfinite(z)):
        raise SimInputError(f"motors must be finite with shape (n, 3), got {np.shape(motors)}")
    tmpl = template(geometry, structure_of(perturbation), frame=frame)
    engine = Engine.shared(tmpl)
    engine.load(perturbation, temperature=temperature)
    raw, _, _ = engine.measure(tmpl.prepare(z), rng=np.random.default_rng(seed), random=random,
                               approach=approach, tol=tol, time=time)
    return quasi_static(tmpl.layout, z, raw)
