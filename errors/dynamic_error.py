"""The model of the dynamic error: the frame's quasi-static inertial deflection, mapped onto each
measuring mode's estimate (issue 11).

At frequencies well below the frame's first natural frequency the moving frame is in
equilibrium with d'Alembert's loads of its rigid motion: every mass element at ``r`` from the
apex carries ``-dm (a + alpha x r + omega x (omega x r))`` (:func:`errors.compliance.respond`).
The legs sliding through their runners add the runners' friction, an axial force on each leg
at its runner, ``(F_c sign(l_dot) + c l_dot) u_i`` (Coulomb and viscous; the spherical joints'
friction torque, ~3 % of it at the runner, is left out). An axial force along a leg has no
moment about the apex: the three together act as one force at the tip. The frame deflects by
``delta`` (the hub's translation at the apex) on top of its gravity sag.

How ``delta`` reaches an estimate (:func:`estimate_error`; the pivots stay on the motor paths,
the encoders read them, the lasers the apex-pivot distances of the deflected frame):

``encoder``  the pivots from the encoders and the lengths from the lasers locate the deflected
             tip itself: the deflection reaches the estimate only at second order (the laser
             reads along the bent leg, not its chord, ``~ h (l - h) theta^2 / (2 l)``).
``paper``    one encoder, the lengths and the *nominal* leg angles: a deflection changes the
             angles between the apex-pivot lines at first order, and so the estimate.
``mechanism`` the encoders and the nominal frame: the estimate does not move, its error is
             ``-delta`` (first order, the whole deflection).
``fused``    all six readings under the frame's constraints (weighted by the readings'
             covariance): first order, between the two.

The model is quasi-static: it holds while the excitation is slow against the first natural
frequency f1 (a dynamic amplification ``1 / (1 - (f / f1)^2)`` grows ~10 % by ``f ~ 0.3 f1``);
the twin's dynamic runs measure where it stops holding. numpy only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import PAPER_GAIN_LIMIT, Geometry, forward, measure, motor_jacobian

from .compliance import FrameModel, respond
from .exceptions import InputError

__all__ = ["RigidMotion", "DynamicErrorModel", "rigid_motion", "runner_friction_force", "estimate_error",
           "dynamic_error_model", "friction_reversal", "length_jacobian", "angular_jacobian",
           "servo_friction_reversal", "friction_load", "backlash_reversal"]


@dataclasses.dataclass(frozen=True, eq=False)
class RigidMotion:
    """The frame's rigid motion along a sampled path of the mechanism (SI, one row per sample).

    poses : kinematics.Pose (n)      the rigid mechanism at the motor commands
    acceleration : (n, 3) m/s^2      of the apex
    angular_velocity : (n, 3) rad/s, angular_acceleration : (n, 3) rad/s^2   of the frame (world)
    length_rates : (n, 3) m/s        dl_i/dt of the legs (their sliding through the runners)
    """

    poses: object
    acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray
    length_rates: np.ndarray


def _derivative(x, dt):
    """Central differences along axis 0 (one-sided at the ends), second order."""
    return np.gradient(x, dt, axis=0, edge_order=2)


def rigid_motion(geometry: Geometry, motors, dt: float) -> RigidMotion:
    """The rigid mechanism's motion at motor commands ``motors`` (n, 3) m sampled every ``dt`` s
    (``kinematics.forward``; velocities and accelerations by finite differences)."""
    z = np.asarray(motors, float)
    if z.ndim != 2 or z.shape[-1] != 3 or len(z) < 3 or not np.all(np.isfinite(z)):
        raise InputError(f"motors must be finite with shape (n >= 3, 3), got {np.shape(motors)}")
    if not dt > 0:
        raise InputError(f"dt must be > 0 s, got {dt}")
    pose = forward(geometry, z, check_limits=False)
    acc = _derivative(_derivative(pose.tip, dt), dt)
    rdot = _derivative(pose.rotation, dt)
    w = np.einsum("nij,nkj->nik", rdot, pose.rotation)  # R' R^T, skew
    omega = 0.5 * np.stack([w[:, 2, 1] - w[:, 1, 2], w[:, 0, 2] - w[:, 2, 0], w[:, 1, 0] - w[:, 0, 1]], axis=-1)
    return RigidMotion(poses=pose, acceleration=acc, angular_velocity=omega,
                       angular_acceleration=_derivative(omega, dt), length_rates=_derivative(pose.lengths, dt))


def runner_friction_force(pose, length_rates, coulomb: float, viscous: float, *, smoothing: float = 0.0) -> np.ndarray:
    """The runners' friction on the frame as one force at the tip (..., 3) N: each leg gets
    ``(F_c sign(l_dot) + c l_dot) u_i`` (an axial force: no moment about the apex).
    ``smoothing`` m/s: ``sign`` becomes ``tanh(l_dot / smoothing)`` (0: the sign itself)."""
    rate = np.asarray(length_rates, float)
    r = np.asarray(pose.pivots, float) - np.asarray(pose.tip, float)[..., None, :]
    u = r / np.linalg.norm(r, axis=-1, keepdims=True)
    s = np.tanh(rate / smoothing) if smoothing > 0 else np.sign(rate)
    return np.einsum("...i,...ij->...j", coulomb * s + viscous * rate, u)


def estimate_error(geometry: Geometry, pose, displacement, mode: str, *, base=None, covariance=None) -> np.ndarray:
    """The error (..., 3) m of a measuring mode's estimate when the frame's tip is displaced by
    ``displacement`` (..., 3) m from the rigid mechanism's ``pose`` (the pivots held), relative to
    the error at ``base`` (..., 3) m (default: no displacement; pass the gravity sag to get the
    dynamic part of a sagged frame). Readings: the encoders of ``pose`` and the lasers' lengths
    of the displaced tip; NaN where the mode has no answer or (paper mode) its gain exceeds
    ``PAPER_GAIN_LIMIT``. ``covariance``: the readings' (fused mode)."""

    def err(d):
        tip = np.asarray(pose.tip, float) + d
        lengths = np.linalg.norm(np.asarray(pose.pivots, float) - tip[..., None, :], axis=-1)
        m = measure(geometry, pose.motors, lengths, mode=mode, strict=False, covariance=covariance)
        out = m.tip - tip
        bad = ~m.ok | ((m.gain > PAPER_GAIN_LIMIT) if mode == "paper" else False)
        return np.where(np.asarray(bad)[..., None], np.nan, out)

    d = np.asarray(displacement, float)
    b = np.zeros_like(d) if base is None else np.broadcast_to(np.asarray(base, float), d.shape)
    return err(b + d) - err(b)


@dataclasses.dataclass(frozen=True, eq=False)
class DynamicErrorModel:
    """The model's prediction along a path (SI, one row per sample).

    deflection : (n, 3) m         the frame's dynamic deflection at the tip (inertia + friction)
    inertial : (n, 3) m           its inertial part
    friction : (n, 3) m           its friction part
    sag : (n, 3) m                the gravity sag it adds to
    errors : {mode: (n, 3) m}     the dynamic error of each mode's estimate
    motion : RigidMotion
    """

    deflection: np.ndarray
    inertial: np.ndarray
    friction: np.ndarray
    sag: np.ndarray
    errors: dict
    motion: RigidMotion


def dynamic_error_model(geometry: Geometry, frame: FrameModel, motors, dt: float, *,
                        modes=("encoder", "paper", "mechanism"), coulomb: float = 0.0, viscous: float = 0.0,
                        covariance=None) -> DynamicErrorModel:
    """The quasi-static inertial (and friction) deflection along the path of motor commands
    ``motors`` (n, 3) m sampled every ``dt`` s, and each mode's dynamic error (module docstring).
    ``coulomb`` N, ``viscous`` N s/m: the runners' friction (default none)."""
    mo = rigid_motion(geometry, motors, dt)
    pose = mo.poses
    sag = respond(frame, pose, gravity=True).tip
    inertial = respond(frame, pose, gravity=False, acceleration=mo.acceleration,
                       angular_velocity=mo.angular_velocity, angular_acceleration=mo.angular_acceleration).tip
    if coulomb or viscous:
        force = runner_friction_force(pose, mo.length_rates, coulomb, viscous)
        fric = respond(frame, pose, force, gravity=False).tip
    else:
        fric = np.zeros_like(inertial)
    total = inertial + fric
    errors = {m: estimate_error(geometry, pose, total, m, base=sag, covariance=covariance) for m in modes}
    return DynamicErrorModel(deflection=total, inertial=inertial, friction=fric, sag=sag, errors=errors, motion=mo)


def friction_reversal(geometry: Geometry, frame: FrameModel, pose, direction, coulomb: float) -> np.ndarray:
    """The tip's reversal (hysteresis) from the runners' Coulomb friction (..., 3) m: the frame's
    deflection after a slow approach along ``direction`` (3,) minus that after the opposite
    approach, each leg stuck at the friction it slid with, ``sign(dl_i)`` of the approach (the
    one-degree-of-freedom closed form, the Coulomb force over the stiffness it acts through: here
    the tripod's compliance times the legs' axial forces, which sum to one force at the tip)."""
    d = np.asarray(direction, float)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise InputError(f"direction must be a non-zero 3-vector, got {direction!r}")
    d = d / np.linalg.norm(d)
    dz = np.linalg.solve(motor_jacobian(geometry, pose), np.broadcast_to(d, np.shape(pose.tip))[..., None])[..., 0]
    r = np.asarray(pose.pivots, float) - np.asarray(pose.tip, float)[..., None, :]
    u = r / np.linalg.norm(r, axis=-1, keepdims=True)
    dp = dz[..., None] * geometry.motor_direction  # (..., 3, 3) each pivot's motion per unit tip motion
    rate = np.einsum("...ij,...ij->...i", u, dp - d)  # dl_i / ds
    force = runner_friction_force(pose, rate, coulomb, 0.0)
    return 2.0 * respond(frame, pose, force, gravity=False).tip


def length_jacobian(geometry: Geometry, pose, *, step: float = 1e-7) -> np.ndarray:
    """dl_i/dz_j (..., 3, 3) of the rigid mechanism at ``pose`` (central differences of
    ``kinematics.forward``, ``step`` m: exact to ~1e-9 relative for these smooth maps)."""
    z = np.asarray(pose.motors, float)
    cols = []
    for j in range(3):
        h = np.zeros(3)
        h[j] = step
        lp = forward(geometry, z + h, check_limits=False).lengths
        lm = forward(geometry, z - h, check_limits=False).lengths
        cols.append((lp - lm) / (2.0 * step))
    return np.stack(cols, axis=-1)


def angular_jacobian(geometry: Geometry, pose, *, step: float = 1e-7) -> np.ndarray:
    """d omega / dz (..., 3, 3): the frame's angular velocity (world) per unit motor rate at
    ``pose`` (central differences of ``kinematics.forward``'s rotation, ``omega = R' R^T``)."""
    z = np.asarray(pose.motors, float)
    r = np.asarray(pose.rotation, float)
    cols = []
    for j in range(3):
        h = np.zeros(3)
        h[j] = step
        dr = (forward(geometry, z + h, check_limits=False).rotation
              - forward(geometry, z - h, check_limits=False).rotation) / (2.0 * step)
        w = np.einsum("...ij,...kj->...ik", dr, r)
        cols.append(0.5 * np.stack([w[..., 2, 1] - w[..., 1, 2], w[..., 0, 2] - w[..., 2, 0],
                                    w[..., 1, 0] - w[..., 0, 1]], axis=-1))
    return np.stack(cols, axis=-1)


def friction_load(geometry: Geometry, pose, direction, coulomb: float, *, joint_coulomb: float = 0.0) -> np.ndarray:
    """The generalized force (..., 3) N on the motor coordinates of the frictions left stuck by a
    slow approach along ``direction`` (3,) to ``pose``: each sliding leg's runner friction
    ``-F_c sign(dl_i)`` and the spherical joints' ``-C sign(R^T omega)`` about the frame's own
    axes (:func:`servo_friction_reversal`), by virtual work ``Q_j = -F_c sum_i sign(dl_i) dl_i/dz_j
    - C sum_k sign(w_k) dw_k/dz_j``. A leg or an axis that does not move in the plan (its rate
    below 1e-6 per metre of tip motion: the differences' rounding) carries none."""
    d = np.asarray(direction, float)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise InputError(f"direction must be a non-zero 3-vector, got {direction!r}")
    d = d / np.linalg.norm(d)
    jt = motor_jacobian(geometry, pose)
    dz = np.linalg.solve(jt, np.broadcast_to(d, np.shape(pose.tip))[..., None])[..., 0]
    jl = length_jacobian(geometry, pose)
    rate = np.einsum("...ij,...j->...i", jl, dz)
    sliding = np.abs(rate) > 1e-6
    q = -coulomb * np.einsum("...i,...ij->...j", np.where(sliding, np.sign(rate), 0.0), jl)
    if joint_coulomb:
        jw = np.einsum("...ki,...kj->...ij", np.asarray(pose.rotation, float), angular_jacobian(geometry, pose))
        spin = np.einsum("...ij,...j->...i", jw, dz)
        turning = np.abs(spin) > 1e-6
        q = q - joint_coulomb * np.einsum("...i,...ij->...j", np.where(turning, np.sign(spin), 0.0), jw)
    return q


def backlash_reversal(geometry: Geometry, pose, direction, gap: float, static_load, coulomb: float, *,
                      joint_coulomb: float = 0.0, inertial_load=None) -> np.ndarray:
    """The tip's reversal (..., 3) m from each drive's lost motion ``gap`` m (between motor and
    carriage, along the motor axis): after the approach along ``+direction`` the motor pushes its
    carriage with ``F = tau - Q`` (``tau`` the ``static_load`` (..., 3) N it holds at rest along
    its axis, the weight; ``Q`` the stuck frictions' load, :func:`friction_load`, over
    ``|motor direction|``), after the opposite approach
    with ``tau + Q``; the carriage rests on the stop it is pushed against, ``-gap/2 sign(F)``
    from the motor (the lower stop when the motor lifts it). The reversal is the + approach minus
    the - approach, through the mechanism's Jacobian: ``dtip/dz (-gap/2) (sign(tau - Q) -
    sign(tau + Q)) / |motor direction|``. Under gravity ``|tau|`` (the weight, ~15 N) outweighs
    ``|Q|`` (~0.1 N): both approaches end on the lower stop and the gap adds nothing; an unloaded
    drive (``tau = 0``) lags behind its motion by half the gap (the paper's lost motion); one
    carrying no force at all (no weight, no friction: ``|F| < 1e-9 N``) ends where the stop's
    deceleration left it, half the gap ahead of its motor (a motor that does not move: in
    place). ``inertial_load`` (..., 3) N, optional: the largest load the stop's deceleration puts
    on each drive (its reflected mass times its deceleration); a drive pushed by less than twice
    it (and more than nothing) may leave its stop as it decelerates and end inside its gap, where
    only the dynamics put it: the result is NaN there (no closed form)."""
    g = float(gap)
    if not (np.isfinite(g) and g >= 0):
        raise InputError(f"gap must be >= 0 m, got {gap!r}")
    tau = np.asarray(static_load, float)
    if tau.shape[-1:] != (3,) or not np.all(np.isfinite(tau)):
        raise InputError(f"static_load must be finite with shape (..., 3), got {np.shape(static_load)}")
    scale = np.linalg.norm(np.asarray(geometry.motor_direction, float), axis=-1)
    # the frictions' load per motor coordinate as a force along each motor's axis (its slide)
    q = friction_load(geometry, pose, direction, coulomb, joint_coulomb=joint_coulomb) / scale
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    jt = motor_jacobian(geometry, pose)
    rate = np.linalg.solve(jt, np.broadcast_to(d, np.shape(pose.tip))[..., None])[..., 0]
    # a motor that does not move (its rate below 1e-9 of the fastest one's: the solve's rounding) is still
    rate = np.where(np.abs(rate) > 1e-9 * np.max(np.abs(rate), axis=-1, keepdims=True), rate, 0.0)
    # no force at rest (below 1e-9 N, rounding): the last push was the stop's deceleration, the
    # motor holding its carriage back, which ends on the leading stop
    eps = 1e-9
    plus, minus = tau - q, tau + q
    undecided = np.zeros(np.shape(plus), bool)
    if inertial_load is not None:
        m_a = np.abs(np.asarray(inertial_load, float))
        undecided = ((np.abs(plus) > eps) & (np.abs(plus) < 2 * m_a)) | ((np.abs(minus) > eps) & (np.abs(minus) < 2 * m_a))
    plus = np.where(np.abs(plus) > eps, plus, -rate)
    minus = np.where(np.abs(minus) > eps, minus, rate)
    dz = -0.5 * g * (np.sign(plus) - np.sign(minus)) / scale
    out = np.einsum("...ij,...j->...i", jt, dz)
    if g > 0:
        out = np.where(np.any(undecided & (np.abs(rate) > 0), axis=-1)[..., None], np.nan, out)
    return out


def servo_friction_reversal(geometry: Geometry, pose, direction, coulomb: float, stiffness: float, *,
                            joint_coulomb: float = 0.0) -> np.ndarray:
    """The tip's reversal (..., 3) m from the runners' Coulomb friction ``coulomb`` N held by the
    motors' position loops of ``stiffness`` N/m per motor coordinate (a rigid frame): after a
    slow approach along ``direction`` each leg's friction ``-F_c sign(dl_i)`` is stuck; by virtual
    work it loads motor ``j`` with ``Q_j = -F_c sum_i sign(dl_i) dl_i/dz_j``, the loop gives way by
    ``Q / k`` (the one-degree-of-freedom closed form per motor: the friction force over the
    stiffness it acts through) and the tip by ``dtip/dz Q / k``; the reversal is the +
    approach minus the - approach, twice that. ``joint_coulomb`` N m: the spherical joints'
    friction, all three together, about each of the frame's own axes (``R^T omega``; the twin's
    box model), loading the motors with ``-C sign(R^T omega)^T R^T d omega/dz`` likewise."""
    if not (np.isfinite(stiffness) and stiffness > 0):
        raise InputError(f"stiffness must be > 0 N/m, got {stiffness}")
    q = friction_load(geometry, pose, direction, coulomb, joint_coulomb=joint_coulomb)
    return 2.0 * np.einsum("...ij,...j->...i", motor_jacobian(geometry, pose), q / stiffness)
