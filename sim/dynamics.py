"""Dynamic runs: a trajectory driven through the position actuators, step by step.

The machine starts from the quasi-static projection at the first command (velocities zero),
then ``mj_step`` runs with ``ctrl`` = the commanded motor slide positions. At every step the
state's connect-constraint violation (the residual), sensors and body poses are recorded.
With the Euler and implicit integrators, ``mj_step`` computes positions and sensors at the
state it starts from, so they describe step k exactly; such runs go through one
``mujoco.rollout`` (the steps in C, the records from sensors of the machine's recording model).
With RK4 the steps run from Python and a ``mj_forward`` is called before each step instead.

Settings are the model's (``ModelSettings``: integrator, timestep, solref/solimp, servo
gains; the defaults are documented there). Any MuJoCo warning (``data.warning``: unstable
simulation, bad qacc, too many constraints, ...) stops the run with
:class:`~sim.exceptions.SimulationWarning`; warnings are checked every ``check_every`` steps and
at the end. Laser noise (the ``ed`` random part) is added to each step's readings; the
other random parts are per-measurement draws of quasi-static runs only.

The elastic frame (``VirtualMachine(frame="elastic")``) runs from Python: its hinges' springs follow
the runners (:class:`FrameSprings`, written before every step). :func:`dynamic_error` compares a
run's estimate with the quasi-static machine's at the same motor positions.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from kinematics import Geometry, lengths_from_lasers, measure

from .exceptions import SimError, SimInputError, SimulationWarning
from .machine import VirtualMachine
from .trajectories import Trajectory

__all__ = ["DynamicRun", "run_trajectory", "servo_commands", "static_load", "path_load", "LOAD_KNOTS", "WARNING_NAMES",
           "TwinModes", "linear_modes", "FrameSprings", "DynamicError", "dynamic_error", "settle_time", "reversal",
           "REVERSAL_RAMP", "mechanism_inertia", "coupled_closed_form"]


def _warning_names():
    import mujoco

    members = mujoco.mjtWarning.__members__
    return tuple(k for k, v in sorted(members.items(), key=lambda kv: int(kv[1])) if k != "mjNWARNING")


WARNING_NAMES = _warning_names()


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicRun:
    """A finished dynamic run (SI; one row per step).

    Attributes
    ----------
    trajectory : Trajectory
    times : (n,) s
    motors : (n, 3) m          commanded motor coordinates
    encoders, lasers : (n, 3) m
    tip_true : (n, 3) m        site ``tip``
    residual : (n,) m          largest connect violation of each step's state
    body_names : tuple of str
    body_pos : (n, nbody, 3) m, body_quat : (n, nbody, 4) (w, x, y, z), world frame
    wall_seconds : s           time spent stepping and recording
    settings : dict            integrator, timestep, solref, solimp, servo gains
    qpos : (n, nq) or None     the state of every step (the steps from Python, e.g. the elastic
                               frame's: its legs' shapes in the recording; None from a rollout)
    """

    trajectory: Trajectory
    times: np.ndarray
    motors: np.ndarray
    encoders: np.ndarray
    lasers: np.ndarray
    tip_true: np.ndarray
    residual: np.ndarray
    body_names: tuple
    body_pos: np.ndarray
    body_quat: np.ndarray
    wall_seconds: float
    settings: dict
    qpos: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.times)

    @property
    def sim_seconds(self) -> float:
        return float(self.steps * self.settings["timestep"])

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    def measurement(self, geometry: Geometry, mode: str = "encoder", covariance=None, strict: bool = True):
        """The micro-CMM's measurement at every step (``kinematics.Measurement``: tip, gain, ...);
        ``covariance`` the fused mode's weights (``kinematics.measure``'s); ``strict=False``: steps
        without an answer (the paper mode's Eq (5) at level pivots) NaN, ``ok`` False."""
        return measure(geometry, self.encoders, lengths_from_lasers(geometry, self.lasers), mode=mode,
                       covariance=covariance, strict=strict)

    def estimate(self, geometry: Geometry, mode: str = "encoder", covariance=None, strict: bool = True) -> np.ndarray:
        """The micro-CMM's estimate of the tip at every step (n, 3) m (``kinematics.measure``)."""
        return self.measurement(geometry, mode, covariance, strict).tip

    def estimation_error(self, geometry: Geometry, mode: str = "encoder", covariance=None) -> np.ndarray:
        """|estimate - tip_true| at every step (n,) m."""
        return np.linalg.norm(self.estimate(geometry, mode, covariance) - self.tip_true, axis=-1)


def _settings_dict(model) -> dict:
    import mujoco

    eq = [i for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_CONNECT]
    a = model.actuator("motor_a")
    return {
        "integrator": mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_"),
        "timestep": float(model.opt.timestep),
        "eq_solref": model.eq_solref[eq[0]].tolist() if eq else None,
        "eq_solimp": model.eq_solimp[eq[0]].tolist() if eq else None,
        "motor_kp": float(a.gainprm[0]),
        "motor_kv": float(-a.biasprm[2]),
        "gravity": model.opt.gravity.tolist(),
        "runner_frictionloss": float(model.dof_frictionloss[model.joint("slide_a").dofadr[0]]),
        "runner_damping": float(model.dof_damping[model.joint("slide_a").dofadr[0]]),
        "solver_tolerance": float(model.opt.tolerance),
    }


class FrameSprings:
    """The elastic frame's hinge springs following the runners during a dynamic run.

    MuJoCo's joint springs have a constant stiffness; the legs' hinges must follow the free
    length ``L = l_home + q_slide - h`` as the legs slide through their runners (:mod:`sim.elastic`).
    :meth:`update` writes, from the state in ``data``, each hinge's ``jnt_stiffness = 3 EI / L``,
    its spring reference ``c(L) g . b`` (the quasi-static solve's, :mod:`sim.equilibrium`), its
    damping ``beta 3 EI / L`` (stiffness-proportional structural damping, ``beta = 2 zeta / w1``:
    the machine file's ratio ``zeta`` on the closed-form frame's first mode at home,
    :func:`errors.tripod_modes`; a mode at ``w`` gets ``zeta w / w1``), and on each runner slide
    the spring energy's force ``-dU/dL = 1.5 EI / L^2 sum (theta - theta_ref)^2`` (the energy
    ``1/2 k(L) (theta - theta_ref)^2`` is then the springs' potential: free motion conserves it),
    into ``qfrc_applied``. It is called before every step (and every evaluation of the
    linearisation): the realisation in the step loop (not MuJoCo's passive callback, global to
    the process, nor a rollout, which cannot change the model between steps) keeps the run's
    steps explicit and testable. ``L`` is the step's own; the reference's leg orientation is the
    last kinematics' (the step before: its change in one step, ~ omega dt ~ 1e-7 rad, is far
    below the reference's ~3e-6 rad).
    """

    def __init__(self, vm: VirtualMachine):
        from errors import tripod_modes
        from kinematics import home_pose

        lay = vm._layout
        el = lay.elastic
        m = vm.model
        self.el = el
        legs = el.legs
        self.ei, self.h, self.mu = legs.bending_stiffness, legs.hub_radius, legs.mass_per_length
        self.a, self.b = legs.beam_part
        self.l_home = np.asarray(lay.l_home, float)
        self.slide_q = np.asarray(lay.slide_q)
        self.slide_v = np.array([m.jnt_dofadr[m.joint(f"slide_{leg}").id] for leg in "abc"])
        self.hinge_q = np.asarray(el.hinge_q)  # (3, 2)
        self.hinge_v = el.hinge_f + lay.free.start  # (3, 2) DOF addresses
        import mujoco

        self.hinge_j = np.array([[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"bend_{leg}_{ax}")
                                  for ax in ("x", "y")] for leg in "abc"])
        self.leg_body = np.asarray(el.leg_body)
        zeta = 0.0 if vm.settings is None else float(vm.settings.structural_damping)
        w1 = 2.0 * np.pi * float(tripod_modes(legs.frame, home_pose(vm.geometry)).frequencies[0])
        self.beta = 2.0 * zeta / w1

    def update(self, m, d) -> None:
        """Write the springs of the state in ``d`` into ``m`` (and the slides' force into ``d``)."""
        from .equilibrium import _reference_numerator

        q = d.qpos
        L = self.l_home + q[self.slide_q] - self.h
        k = 3.0 * self.ei / L
        coef = np.array([self.mu * _reference_numerator(float(x), self.a, self.b) for x in L]) / (6.0 * self.ei * L)
        g = m.opt.gravity
        r = d.xmat[self.leg_body]  # (3, 9) row-major
        gx = g[0] * r[:, 0] + g[1] * r[:, 3] + g[2] * r[:, 6]  # g . R e_x
        gy = g[0] * r[:, 1] + g[1] * r[:, 4] + g[2] * r[:, 7]  # g . R e_y
        ref = np.stack([-coef * gy, coef * gx], axis=1)  # b_x = -R e_y, b_y = R e_x
        m.jnt_stiffness[self.hinge_j] = k[:, None]
        m.qpos_spring[self.hinge_q] = ref
        m.dof_damping[self.hinge_v] = self.beta * k[:, None]
        dev = q[self.hinge_q] - ref
        d.qfrc_applied[self.slide_v] = 1.5 * self.ei / (L * L) * np.sum(dev * dev, axis=1)


def _springs(vm):
    """The :class:`FrameSprings` of an elastic machine (None: the rigid frame), set to its state."""
    import mujoco

    if not getattr(vm, "elastic", False):  # the rigid frame (the reference machine has no springs either)
        return None
    springs = vm.__dict__.get("_frame_springs")
    if springs is None:  # one per machine (its settings and model are fixed)
        springs = vm.__dict__["_frame_springs"] = FrameSprings(vm)
    mujoco.mj_kinematics(vm.model, vm.data)
    springs.update(vm.model, vm.data)
    return springs


def _loop_rows(m, d) -> np.ndarray:
    """The loops' 9 rows of the constraint Jacobian (9, nv), dense whatever the model's storage
    (the first rows of ``efc_J``: the three ball-joint equalities, as the template checks)."""
    import mujoco

    if mujoco.mj_isSparse(m):
        jac = np.zeros((d.nefc, m.nv))
        mujoco.mju_sparse2dense(jac, d.efc_J, d.efc_J_rownnz, d.efc_J_rowadr, d.efc_J_colind)
        return jac[:9]
    return d.efc_J[:9 * m.nv].reshape(9, m.nv).copy()


def static_load(vm: VirtualMachine) -> np.ndarray:
    """The force (3,) N each motor slide must apply to hold ``vm``'s current state at rest:
    gravity (and the passive forces) on the free DOFs balanced by the loops' constraint forces
    ``J_free^T f = bias - passive`` (least squares: on the elastic frame, whose springs are set to
    the state first, the free DOFs outnumber the loops' rows), the rest carried by the motors (and their backlash DOFs):
    ``tau = (bias - passive - J^T f)`` on the held DOFs. The state must be on the loops (a
    quasi-static projection)."""
    import mujoco

    m, d = vm.model, vm.data
    saved = d.qvel.copy()
    d.qvel[:] = 0.0
    _springs(vm)
    mujoco.mj_forward(m, d)
    lay = vm._layout
    j = _loop_rows(m, d)
    load = d.qfrc_bias - d.qfrc_passive
    # the elastic frame: more free DOFs than loop rows, the balance consistent at its equilibrium
    f = np.linalg.lstsq(j[:, lay.free].T, load[lay.free], rcond=None)[0]
    held = load - j.T @ f
    tau = np.array([held[m.joint(f"motor_{l}").dofadr[0]] for l in "abc"])
    for i, (_, v, _) in vm._backlash.items():
        tau[i] += held[v]
    d.qvel[:] = saved
    mujoco.mj_forward(m, d)
    return tau


#: the static load of a feedforward is computed at this many commands along the path (interpolated)
LOAD_KNOTS = 33


def path_load(vm: VirtualMachine, motors) -> np.ndarray:
    """The static load (n, 3) N along motor commands ``motors`` (n, 3): :func:`static_load` of the
    quasi-static machine at :data:`LOAD_KNOTS` commands evenly along the path (every distinct one
    of a shorter path), linear in between (the load is smooth in the pose). Leaves ``vm`` at
    the last knot."""
    z = np.asarray(motors, float)
    knots = np.unique(np.linspace(0, len(z) - 1, min(LOAD_KNOTS, len(z))).astype(int))
    loads = []
    for k in knots:
        vm.reset()
        vm.measure(z[k], random=False, approach=1)
        loads.append(static_load(vm))
    loads = np.array(loads)
    idx = np.arange(len(z))
    return np.stack([np.interp(idx, knots, loads[:, j]) for j in range(3)], axis=-1)


def servo_commands(vm: VirtualMachine, trajectory: Trajectory, load=None) -> np.ndarray:
    """The position actuators' controls (n, 3) of ``trajectory``: the slide positions and, when
    ``vm.settings.feedforward``, the offset that makes the PD loop's force
    ``kp (x_c - x) + kv (v_c - v) + m a_c + tau`` (the plan's velocity ``v_c`` and acceleration
    ``a_c`` by central differences, ``m`` the settings' ``servo_mass``, ``tau`` the static load
    along the path, :func:`path_load`, or ``load`` (3,) or (n, 3) N). Call it before the
    run's start state is set (it moves ``vm``).

    Step ``k`` holds its control over the whole step (from ``times[k]`` to ``times[k] + dt``):
    the control is the plan at the step's middle (the mean of samples ``k`` and ``k + 1``; the
    last sample's as it is), not at its start, which would delay the command by half a step
    (a lag that halving the step halves: the settle times' first-order error)."""
    ctrl = vm.slide_positions(trajectory.motors)
    s = vm.settings
    if s is not None and s.feedforward:
        tau = path_load(vm, trajectory.motors) if load is None else np.asarray(load, float)
        v = np.gradient(ctrl, trajectory.dt, axis=0) if len(ctrl) > 2 else np.zeros_like(ctrl)
        a = np.gradient(v, trajectory.dt, axis=0) if len(ctrl) > 2 else np.zeros_like(ctrl)
        ctrl = ctrl + (s.motor_kv * v + s.servo_mass * a + tau) / s.motor_kp
    mid = ctrl.copy()
    mid[:-1] = 0.5 * (ctrl[:-1] + ctrl[1:])
    return mid


def _check_warnings(d, seen, step, time_s):
    for i, name in enumerate(WARNING_NAMES):
        w = d.warning[i]
        if w.number > seen[i]:
            raise SimulationWarning(name, step, time_s, f"info {w.lastinfo}")


def _refuse_quasi_static_only(vm) -> None:
    """A dynamic run or linearisation holds neither the real guides, joints and lasers nor a
    temperature field (both are realised per quasi-static configuration): refuse them, named."""
    if getattr(vm.perturbation, "components", None) is not None:
        raise SimInputError("a dynamic run does not hold the real guides, joints and lasers (they are "
                            "realised per quasi-static configuration, sim.components): use a perturbation "
                            "without components")
    if getattr(vm, "temperature", None) is not None:
        raise SimInputError("thermal expansion is modelled in quasi-static measurements only: a dynamic run "
                            "needs a machine without a temperature field")


def run_trajectory(vm: VirtualMachine, trajectory: Trajectory, *, noise: bool = True,
                   check_every: int = 50, progress=None, loop: bool = False, load=None) -> DynamicRun:
    """Drive ``trajectory`` through ``vm``'s actuators and record every step.

    The steps run in C, in one ``mujoco.rollout`` of the machine's recording model (the same
    model with sensors for every body's pose and both ends of every loop, :attr:`VirtualMachine.recorder`),
    which records the state and the sensors of every step. With RK4 (whose ``mj_step`` leaves
    its last stage in the data) or ``loop=True`` the steps run from Python, one ``mj_step``
    at a time; so do the elastic frame's (:class:`FrameSprings`: its hinges' springs follow the
    runners, written before every step). A MuJoCo warning during a rollout is located by running the steps from Python
    again (they are deterministic): the run stops at it either way.

    Parameters
    ----------
    vm : VirtualMachine  (its model's timestep must equal ``trajectory.dt``)
    noise : bool         add the lasers' noise (seeded, ``vm.rng``) to the readings
    check_every : int    steps between checks of MuJoCo's warning counters (Python steps)
    progress : callable(done, total), optional
    loop : bool          the steps from Python (the reference the rollout is tested against)
    load : (n, 3) N, optional   the feedforward's load in place of the static one (:func:`servo_commands`)
    """
    import mujoco

    _refuse_quasi_static_only(vm)
    m, d = vm.model, vm.data
    if abs(m.opt.timestep - trajectory.dt) > 1e-15:
        raise SimInputError(f"trajectory dt {trajectory.dt} s differs from the model timestep {m.opt.timestep} s")
    n = len(trajectory.times)
    ctrl = servo_commands(vm, trajectory, load=load)
    vm.reset()
    vm.measure(trajectory.motors[0], random=False, approach=1)  # consistent, at rest
    for qa, _, half in vm._backlash.values():
        # start just inside the lower stop, so that the limit holds the carriage from step 0
        # (MuJoCo activates a limit only at negative distance; from exactly on the stop the
        # carriage would fall freely for one step, g dt^2 ~ 1e-5 m)
        d.qpos[qa] = -half - 1e-8
    d.qvel[:] = 0.0
    d.qacc_warmstart[:] = 0.0
    d.time = 0.0
    springs = _springs(vm)
    rk4 = m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    t0 = time.perf_counter()
    rec = None if (rk4 or loop or springs is not None) else _rollout(vm, ctrl, progress)
    if rec is None:
        rec = _python_steps(vm, ctrl, rk4, check_every, progress, springs)
    enc, las, tip, res, bpos, bquat = rec[:6]
    qpos = rec[6] if len(rec) > 6 else None
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(n, n)
    if np.any(las < 0):
        k = int(np.flatnonzero(np.any(las < 0, axis=1))[0])
        raise SimError(f"a laser beam missed its reflector at step {k} (reading {las[k].tolist()})")
    if noise:
        sigma = np.array([m.sensor_noise[m.sensor(f"laser_{l}").id] for l in "abc"])
        if np.any(sigma > 0):
            las = las + vm.rng.normal(size=las.shape) * sigma
    names = tuple(m.body(i).name for i in range(1, m.nbody))
    return DynamicRun(trajectory=trajectory, times=trajectory.times.copy(), motors=trajectory.motors,
                      encoders=vm.encoders_from_slides(enc), lasers=las, tip_true=tip,
                      residual=res.max(axis=1) if res.size else np.zeros(n), body_names=names,
                      body_pos=bpos, body_quat=bquat, wall_seconds=wall, settings=_settings_dict(m), qpos=qpos)


def _rollout(vm, ctrl, progress):
    """The steps in one ``mujoco.rollout`` of the recording model; None after a MuJoCo warning
    (the caller runs the steps from Python to stop at it)."""
    import mujoco
    from mujoco import rollout

    from .engine import RECORDING_PREFIX

    m, d = vm.model, vm.data
    engine = vm.recorder
    rm, rd = engine.model, engine.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    mujoco.mj_resetData(rm, rd)
    seen = [rd.warning[i].number for i in range(len(WARNING_NAMES))]
    n = len(ctrl)
    sens = np.empty((1, n, rm.nsensordata))
    states = np.empty((1, n, mujoco.mj_stateSize(rm, spec)))
    rollout.rollout(rm, rd, state0[None], ctrl[None], initial_warmstart=np.zeros((1, rm.nv)),
                    state=states, sensordata=sens)
    if any(rd.warning[i].number > seen[i] for i in range(len(WARNING_NAMES))):
        return None
    mujoco.mj_setState(m, d, states[0, -1], spec)  # the machine ends where the run ended
    s = sens[0]
    adr = lambda name: int(rm.sensor_adr[rm.sensor(name).id])  # noqa: E731
    enc, las, tip = s[:, vm._enc], s[:, vm._las], s[:, vm._tip_sensor:vm._tip_sensor + 3]
    names = [rm.body(i).name for i in range(1, rm.nbody)]
    pos = np.array([adr(f"{RECORDING_PREFIX}pos_{b}") for b in names])
    quat = np.array([adr(f"{RECORDING_PREFIX}quat_{b}") for b in names])
    bpos = s[:, pos[:, None] + np.arange(3)]
    bquat = s[:, quat[:, None] + np.arange(4)]
    eq = [k for k in range(rm.neq) if rm.eq_type[k] == mujoco.mjtEq.mjEQ_CONNECT]
    ends = [(adr(f"{RECORDING_PREFIX}end1_{k}"), adr(f"{RECORDING_PREFIX}end2_{k}")) for k in eq]
    res = np.stack([np.linalg.norm(s[:, a:a + 3] - s[:, b:b + 3], axis=-1) for a, b in ends], axis=1) \
        if ends else np.zeros((n, 0))
    return enc, las, tip, res, bpos, bquat


def _python_steps(vm, ctrl, rk4, check_every, progress, springs=None):
    """The steps from Python, reading the data after each ``mj_step`` (before it with RK4);
    ``springs`` (:class:`FrameSprings`) written before each step."""
    import mujoco

    m, d = vm.model, vm.data
    n = len(ctrl)
    seen = [d.warning[i].number for i in range(len(WARNING_NAMES))]
    nb = m.nbody - 1
    enc, las, tip = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    eq_rows = 3 * int(sum(m.eq_type == mujoco.mjtEq.mjEQ_CONNECT))
    res = np.empty((n, eq_rows // 3))
    bpos, bquat = np.empty((n, nb, 3)), np.empty((n, nb, 4))
    qpos = np.empty((n, m.nq))
    sd, sl, st = vm._enc, vm._las, vm._tip_sensor
    every = max(1, n // 100)
    for k in range(n):
        d.ctrl[:] = ctrl[k]
        qpos[k] = d.qpos
        if rk4:  # RK4 leaves its last stage in data: evaluate step k first
            mujoco.mj_forward(m, d)
            if springs is not None:
                springs.update(m, d)
        else:
            if springs is not None:
                springs.update(m, d)  # mj_step evaluates step k, then integrates: read after it
            mujoco.mj_step(m, d)
        s = d.sensordata
        enc[k], las[k], tip[k] = s[sd], s[sl], s[st:st + 3]
        res[k] = np.linalg.norm(d.efc_pos[:eq_rows].reshape(-1, 3), axis=-1)
        bpos[k], bquat[k] = d.xpos[1:], d.xquat[1:]
        if rk4:
            mujoco.mj_step(m, d)
        if k % check_every == 0:
            _check_warnings(d, seen, k, d.time)
        if progress is not None and k % every == 0:
            progress(k, n)
    _check_warnings(d, seen, n, d.time)
    return enc, las, tip, res, bpos, bquat, qpos


@dataclasses.dataclass(frozen=True, eq=False)
class TwinModes:
    """The twin's oscillating modes about its static equilibrium at one command (SI).

    motors : (3,) m                  the command (the loops hold it, the static load fed forward)
    frequencies_hz : (k,)            undamped natural frequencies |s| / 2 pi, ascending
    damping_ratios : (k,)            -Re(s) / |s|
    tip_shapes : (k, 3)              each mode's tip motion (unit vectors, the largest component > 0)
    dropped : int                    eigenvalues that do not oscillate or are the soft loops'
                                     critically damped ones (zeta > 0.99): not the machine's modes
    """

    motors: np.ndarray
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    tip_shapes: np.ndarray
    dropped: int

    def to_dict(self) -> dict:
        return {"motors_m": self.motors.tolist(), "frequencies_hz": self.frequencies_hz.tolist(),
                "damping_ratios": self.damping_ratios.tolist(), "mode_shapes": self.tip_shapes.tolist(),
                "dropped_eigenvalues": self.dropped}


def linear_modes(vm: VirtualMachine, motors, *, eps: float = 1e-7) -> TwinModes:
    """The modes of ``vm`` (its servos and, in its settings, the feedforward of the static load)
    linearised about its static equilibrium at motor command ``motors`` (3,) m: the continuous
    system ``d/dt (q, v) = (v, qacc(q, v))`` by central differences of ``mj_forward``'s
    acceleration (``eps`` in the tangent space of each DOF and velocity; the integrator plays no
    part), its eigenvalues ``s``; only the oscillating ones (Im s > 0) are modes. Raises
    :class:`SimError` if the equilibrium or the linearisation fails (a non-finite acceleration)."""
    import mujoco

    z = np.asarray(motors, float)
    if z.shape != (3,) or not np.all(np.isfinite(z)):
        raise SimInputError(f"motors must be a finite 3-vector, got {motors!r}")
    _refuse_quasi_static_only(vm)
    m, d = vm.model, vm.data
    vm.reset()
    vm.measure(z, random=False, approach=1)
    tau = static_load(vm)
    kp = float(m.actuator("motor_a").gainprm[0])
    d.qvel[:] = 0.0
    d.ctrl[:] = vm.slide_positions(z) + tau / kp
    q0 = d.qpos.copy()
    nv = m.nv
    # Coulomb friction has no linearisation (its force jumps at v = 0): the modes are those of
    # the machine sliding freely (viscous friction kept); the model's friction is restored after
    friction = m.dof_frictionloss.copy()
    m.dof_frictionloss[:] = 0.0
    springs = _springs(vm)  # the elastic frame: the hinges' springs follow the state (FrameSprings)

    def acc(dq, dv):
        q = q0.copy()
        mujoco.mj_integratePos(m, q, dq, 1.0)
        d.qpos[:] = q
        d.qvel[:] = dv
        if springs is not None:
            mujoco.mj_kinematics(m, d)
            springs.update(m, d)
        mujoco.mj_forward(m, d)
        return d.qacc.copy()

    a0 = acc(np.zeros(nv), np.zeros(nv))
    if not np.all(np.isfinite(a0)):
        m.dof_frictionloss[:] = friction
        raise SimError(f"the linearisation at motors {z.tolist()} m failed: non-finite acceleration")
    a = np.zeros((2 * nv, 2 * nv))
    a[:nv, nv:] = np.eye(nv)
    e = np.eye(nv) * eps
    for i in range(nv):
        a[nv:, i] = (acc(e[i], 0 * e[i]) - acc(-e[i], 0 * e[i])) / (2 * eps)
        a[nv:, nv + i] = (acc(0 * e[i], e[i]) - acc(0 * e[i], -e[i])) / (2 * eps)
    m.dof_frictionloss[:] = friction
    d.qpos[:] = q0
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    if not np.all(np.isfinite(a)):
        raise SimError(f"the linearisation at motors {z.tolist()} m failed: non-finite derivatives")
    lam, vec = np.linalg.eig(a)
    # oscillating: Im s > 0, and not the soft loops' critically damped pairs (their dampratio 1,
    # split by rounding into zeta ~ 1 - 1e-4 .. 1 - 1e-7)
    osc = np.flatnonzero((lam.imag > 1e-9 * np.abs(lam).max()) & (-lam.real < (1.0 - 1e-2) * np.abs(lam)))
    order = osc[np.argsort(np.abs(lam[osc]))]
    # each mode's tip motion: the tip site's translational Jacobian times the mode's DOF motion
    jac = np.zeros((3, nv))
    mujoco.mj_jacSite(m, d, jac, None, m.site("tip").id)
    shapes = []
    for k in order:
        t = jac @ vec[:nv, k]
        t = t * np.exp(-1j * np.angle(t[np.argmax(np.abs(t))]))  # the largest component real
        t = t.real
        n = np.linalg.norm(t)
        shapes.append(t / n if n > 0 else t)
    lam = lam[order]
    return TwinModes(motors=z, frequencies_hz=np.abs(lam) / (2 * np.pi), damping_ratios=-lam.real / np.abs(lam),
                     tip_shapes=np.array(shapes).reshape(-1, 3), dropped=int(2 * nv - 2 * len(order)))


def settle_time(times, tips, end_index: int, threshold: float, *, end_time: float | None = None) -> float:
    """The time (s) after sample ``end_index`` (the commanded move's end) until the tip stays
    within ``threshold`` m of its final position (the last sample): the last crossing of the
    threshold, interpolated linearly between the samples on either side (0 if the tip is
    inside from ``end_index`` on); NaN when even the last but one is outside (the run ends
    before the tip settles). ``end_time`` (s): the plan's exact end, between sample
    ``end_index`` and the next (the samples of a plan stop up to a step before its end: measured
    from the sample, the settle time would carry that error, first order in the step)."""
    t = np.asarray(times, float)
    p = np.asarray(tips, float)
    if not threshold > 0:
        raise SimInputError(f"threshold must be > 0 m, got {threshold}")
    if not 0 <= end_index < len(t):
        raise SimInputError(f"end_index must be in 0 .. {len(t) - 1}, got {end_index}")
    e = np.linalg.norm(p[end_index:] - p[-1], axis=-1)
    out = np.flatnonzero(e >= threshold)
    if out.size == 0:
        return 0.0
    k = int(out[-1])  # the last sample outside; the crossing is between it and the next (linear)
    if end_index + k + 1 >= len(t) - 1:
        return float("nan")
    frac = (e[k] - threshold) / (e[k] - e[k + 1])
    origin = t[end_index] if end_time is None else float(end_time)
    return max(0.0, float(t[end_index + k] + frac * (t[end_index + k + 1] - t[end_index + k]) - origin))


def mechanism_inertia(vm: VirtualMachine, motors) -> tuple[np.ndarray, np.ndarray]:
    """The mechanism's inertia and viscous damping reflected onto the motor slides at command
    ``motors`` (3,) m of ``vm``'s quasi-static machine: ``(T^T M T, T^T D T)`` (3, 3) kg and N s/m,
    ``T`` (nv, 3) the DOFs' velocity per unit slide velocity (the loops' constraint Jacobian
    ``J_free v_free = -J_motor v_motor``; a backlash DOF closed, 0), ``M`` MuJoCo's full inertia
    matrix (armature included) and ``D`` the DOFs' damping. Leaves ``vm`` at that state."""
    import mujoco

    z = np.asarray(motors, float)
    if z.shape != (3,) or not np.all(np.isfinite(z)):
        raise SimInputError(f"motors must be a finite 3-vector, got {motors!r}")
    if getattr(vm, "elastic", False):
        raise SimInputError("mechanism_inertia reflects a rigid frame's inertia onto the motors (the loops fix its "
                            "DOFs); the elastic frame's bending DOFs are not fixed by them: use frame='rigid'")
    m, d = vm.model, vm.data
    vm.reset()
    vm.measure(z, random=False, approach=1)
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    lay = vm._layout
    j = _loop_rows(m, d)
    motor_v = [int(m.joint(f"motor_{leg}").dofadr[0]) for leg in "abc"]
    t = np.zeros((m.nv, 3))
    t[motor_v, np.arange(3)] = 1.0
    t[lay.free] = -np.linalg.solve(j[:, lay.free], j[:, motor_v])
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    return t.T @ full @ t, t.T @ np.diag(m.dof_damping) @ t


#: the sin^2 ramps of a reversal's approach (s)
REVERSAL_RAMP = 0.4


def reversal(vm: VirtualMachine, point, direction, distance: float, *, speed: float = 5e-4,
             ramp: float = REVERSAL_RAMP, dwell: float = 0.2, model_feedforward: bool = True,
             runs: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The reversal (hysteresis) of the tip at ``point`` (3,) m approached along ``direction``
    (3,): a slow move of ``distance`` m onto the point from the - side minus one from the + side
    (rest to rest, sin^2 ramps of ``ramp`` s, ``speed`` m/s). Returns ``(at_stop, after_dwell)``
    (3,) m: the difference when the command stops, and after ``dwell`` s at rest. ``runs``: a
    list that receives the two :class:`DynamicRun` (the + approach first).

    ``model_feedforward`` (with the settings' feedforward on): the command carries the
    mechanism's own inertia and viscous damping reflected onto the motors
    (:func:`mechanism_inertia` at the point, ``M a_c + D v_c`` in place of the scalar
    ``servo_mass a_c``; over the approach's fraction of a millimetre they do not change), a
    model-based feedforward: the loops then lag only by the Coulomb friction, constant while
    the joints slide, and every friction keeps the sign of its rate in the plan to the stop
    (with the scalar mass the loops' inertial lag, ~ the mass error times the ramp's end jerk
    ``speed pi^2 / (2 ramp^2)``, moves the slowest joints at the end: the reversal then meets
    the Coulomb closed form within 2.9 % over the 30 points, with this feedforward 0.5 %).
    The machine file's solver tolerance matters as much: MuJoCo's default (1e-8) stops the
    constraint solver early while the machine comes to rest and leaves the frictions' forces
    wrong (with the scalar mass 21 of the 60 x/y cases above 5 %, worst 27 %; with this
    feedforward 7, worst 12 %). With backlash in ``vm`` (joints
    ``backlash_i``) each carriage sits in its gap on the side the motor pushes it to: under
    gravity always the lower stop (the weight outweighs the friction), so that only an
    unloaded drive adds its gap to the reversal (:func:`errors.backlash_reversal`)."""
    from kinematics import inverse

    from .trajectories import move

    p = np.asarray(point, float)
    d = np.asarray(direction, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise SimInputError(f"point must be a finite 3-vector, got {point!r}")
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise SimInputError(f"direction must be a non-zero 3-vector, got {direction!r}")
    for name, v in (("distance", distance), ("speed", speed), ("ramp", ramp)):
        if not (np.isfinite(v) and v > 0):
            raise SimInputError(f"{name} must be > 0, got {v}")
    if not (np.isfinite(dwell) and dwell >= 0):
        raise SimInputError(f"dwell must be >= 0 s, got {dwell}")
    d = d / np.linalg.norm(d)
    dt = vm.model.opt.timestep
    s = vm.settings
    inertia = None
    if model_feedforward and s is not None and s.feedforward:
        inertia = mechanism_inertia(vm, inverse(vm.geometry, p))
    stop, rest = [], []
    for sign in (1.0, -1.0):
        tr = move(vm.geometry, p - sign * distance * d, p, speed, dt, ramp=ramp, dwell=dwell)
        load = None
        if inertia is not None:
            x = vm.slide_positions(tr.motors)
            v = np.gradient(x, dt, axis=0)
            a = np.gradient(v, dt, axis=0)
            mass, damping = inertia
            load = path_load(vm, tr.motors) + a @ (mass - s.servo_mass * np.eye(3)).T + v @ damping.T
        run = run_trajectory(vm, tr, noise=False, load=load)
        if runs is not None:
            runs.append(run)
        stop.append(run.tip_true[len(tr.times) - int(round(dwell / dt)) - 1])
        rest.append(run.tip_true[-1])
    return stop[0] - stop[1], rest[0] - rest[1]


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicError:
    """A run's tip error at samples of it, and its dynamic part (SI; one row per sample).

    index : (k,) int            the run's samples
    times : (k,) s
    error : (k, 3) m            the machine's estimate (``mode``, the nominal geometry) minus the true tip
    quasi_static_error : (k, 3) m   the same at rest at the same motor positions (the encoders' readings)
    dynamic : (k, 3) m          ``error - quasi_static_error - rest_offset``: what the motion adds
                                to the error
    deflection : (k, 3) m       the true tip minus the quasi-static true tip: the frame's dynamic
                                deflection (``dynamic + deflection`` is the estimate's own change)
    rest_offset : (3,) m        ``error - quasi_static_error`` at the last sample before the command
                                moves (at rest, after the run's initial hold):
                                the soft loops' static violation under the machine's weight (the
                                dynamic twin's readings differ from the exact projection's by it,
                                ~2.6e-10 m in encoder mode), not a dynamic error
    mode : str
    """

    index: np.ndarray
    times: np.ndarray
    error: np.ndarray
    quasi_static_error: np.ndarray
    dynamic: np.ndarray
    deflection: np.ndarray
    rest_offset: np.ndarray
    mode: str

    def summary(self) -> dict:
        n = np.linalg.norm(self.dynamic, axis=-1)
        e = np.linalg.norm(self.error, axis=-1)
        return {"max_dynamic_error_m": float(n.max()), "rms_dynamic_error_m": float(np.sqrt(np.mean(n * n))),
                "max_tip_error_m": float(e.max()), "rms_tip_error_m": float(np.sqrt(np.mean(e * e))),
                "max_deflection_m": float(np.linalg.norm(self.deflection, axis=-1).max())}


def dynamic_error(vm: VirtualMachine, run: DynamicRun, *, mode: str = "encoder", index=None,
                  samples: int = 200, covariance=None) -> DynamicError:
    """The tip error of ``run``'s estimate (``mode``, ``vm.geometry`` nominal) against the truth
    and its dynamic part: the error minus that of the quasi-static machine (``vm.measure``, no
    random parts) at the motor positions the encoders read at the same samples. The samples:
    ``index`` (ints into the run), default ``samples`` evenly from the last sample before the
    command moves (the soft loops have settled in the run's hold) to the end; that sample before
    the command moves (at rest) is evaluated too, its difference is the rest offset taken off (a run
    without a hold: its first sample, offset 0). Moves ``vm``."""
    g = vm.geometry
    moved = np.flatnonzero(np.any(run.motors != run.motors[0], axis=1))
    rest = max(int(moved[0]) - 1, 0) if moved.size else run.steps - 1
    start = rest if moved.size else 0
    idx = (np.unique(np.linspace(start, run.steps - 1, min(int(samples), run.steps - start)).astype(int))
           if index is None else np.asarray(index, int))
    if idx.ndim != 1 or idx.size == 0 or idx.min() < 0 or idx.max() >= run.steps:
        raise SimInputError(f"index must be sample numbers in 0 .. {run.steps - 1}")
    idx = np.concatenate([[rest], idx])
    moving = measure(g, run.encoders[idx], lengths_from_lasers(g, run.lasers[idx]), mode=mode,
                     covariance=covariance, strict=False).tip
    vm.reset()
    qs = vm.measure(run.encoders[idx], random=False, approach=1)
    still = qs.estimate(g, mode).tip if covariance is None else measure(
        g, qs.encoders, lengths_from_lasers(g, qs.lasers), mode=mode, covariance=covariance).tip
    err = moving - run.tip_true[idx]
    qerr = still - qs.tip_true
    offset = err[0] - qerr[0]
    k = slice(1, None)
    return DynamicError(index=idx[k], times=run.times[idx[k]], error=err[k], quasi_static_error=qerr[k],
                        dynamic=err[k] - qerr[k] - offset, deflection=(run.tip_true[idx] - qs.tip_true)[k],
                        rest_offset=offset, mode=mode)


def coupled_closed_form(vm: VirtualMachine, settings, pose, legs: str = "ritz", **overrides):
    """The closed form of the elastic twin's modes at ``pose`` (``errors.coupled_modes``: the frame
    on the servo-held motors) with the twin's own inputs: the loops' gains of ``settings``, the
    motors' and runners' masses and the runners' inertia from the machine file, the hub's inertia
    as the MJCF writes it (:func:`sim.elastic.mass_properties`), the structural damping of
    :class:`FrameSprings`; ``legs`` "ritz" (the independent model) or "hinge" (the twin's hinged
    bars); ``overrides`` replace any of :func:`errors.coupled_modes`' keywords (e.g.
    ``stiffness_factor``, ``kp``)."""
    from errors import FrameModel, coupled_modes

    from .elastic import mass_properties

    g = vm.geometry
    h = np.array(mass_properties(g).hub_inertia)
    hub = np.array([[h[0], h[3], h[4]], [h[3], h[1], h[5]], [h[4], h[5], h[2]]])
    p = g.physics
    args = dict(motor_mass=settings.armature + p.carriage_mass, runner_mass=p.runner_mass, kp=settings.motor_kp,
                kv=settings.motor_kv, structural_damping=FrameSprings(vm).beta, legs=legs, hub_inertia=hub,
                runner_inertia=p.runner_inertia)
    args.update(overrides)
    frame = FrameModel.from_geometry(g, bearings=vm.template.bearings)
    return coupled_modes(frame, pose, g.motor_direction, **args)
