"""The MJCF of the micro-CMM, generated from the :class:`kinematics.Geometry`.

``models/tetracmm/tetracmm.xml`` (the machine), ``scene.xml`` (machine + floor, light,
reference balls) and ``assets/*.stl`` (trimesh's shapes, :mod:`sim._meshes`) are written by
:func:`write_model` from ``models/machine.toml``; a test fails if the committed files differ
from what this module writes. Regenerate with ``python -m sim.mjcf``.

Kinematic tree (the loops are closed by ``connect`` equalities, the notes' well-conditioned
layout; with the legs welded, 12 DOF - 9 constraint rows = the 3 motors)::

    world
    ├── carriage_i    slide joint motor_i along the motor path; site pivot_i (spherical-joint centre)
    └── frame         free joint; site tip (probe ball centre = apex); body coordinates of
        │             kinematics (origin at the apex, +z up); hub and stylus (their masses)
        └── leg_i     +z along leg i (apex -> pivot); its tube (mass, mesh) and reflector;
            │         hinges bend_i_x, bend_i_y at the root, the hub radius up the leg
            │         (:mod:`sim.elastic`: stiffness 3 EI / L, the spring reference of the tube's weight)
            └── runner_i   slide joint slide_i along the leg [bearing slides bear_i_x, bear_i_y
                           across it, when the machine file's bearings are enabled]; sites
                           runner_pivot_i, laser_origin_i; reference ball ball_s_i
                           (carriage_i carries ball_m_i)

    equality connect spherical_i: runner_pivot_i == pivot_i (the spherical joint)
    sensor rangefinder laser_i from laser_origin_i down the leg's bore to reflector_i

The file is the physical machine, the elastic frame (its hinge springs written at their home
values; the ``discrete`` integrator keeps its kHz hub modes stable); the rigid frame of the
geometric checks and of every dynamic run is the same model without the hinge and bearing
joints (:func:`sim.machine.machine_spec`). Every mass is the machine file's (:func:`sim.elastic.mass_properties`).

The laser origin sits the machine file's ``parts.laser_setback_m`` below the pivot on the runner
and the reflector's face ``d_i`` minus that above the apex on the leg, so the rangefinder reads
``r_i = l_i - d_i`` (§5.6, ``l_i = d_i + r_i``). Every orientation is written as an explicit
quaternion, every number as the shortest text that reads back as the same double, so the compiled model reproduces
the geometry to rounding. The dimensions of the parts that the paper leaves open are the
module constants below (visual only, except the laser set-back).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from kinematics import LEGS, ConfigError, Geometry, home_pose, load_geometry

from . import _meshes
from .elastic import BEARING_JOINTS, BEND_JOINTS, HINGE_AXES, elastic_legs, home_springs, leg_root_check, mass_properties
from .quaternions import quat_to_matrix, quat_z_to, rotation_to_quat  # noqa: F401  (machine.py imports one here)

__all__ = ["ModelSettings", "MODEL_DIR", "MACHINE_XML", "SCENE_XML", "BALL_RADIUS",
           "BALL_S_OFFSET", "machine_xml", "scene_xml", "meshes", "generated_files", "write_model",
           "ball_m_offsets", "ball_s_offsets", "reference_balls"]

MODEL_DIR = Path(__file__).resolve().parent.parent / "models" / "tetracmm"
MACHINE_XML = MODEL_DIR / "tetracmm.xml"
SCENE_XML = MODEL_DIR / "scene.xml"

REFLECTOR_RADIUS = 0.0055  # m
REFLECTOR_HALF = 0.001     # m, half thickness; the face towards the laser is the reflecting one
RUNNER_WALL, RUNNER_HALF = 0.006, 0.020  # m, the runner block around the tube (1 mm clearance)
CARRIAGE_SIZE = (0.030, 0.060, 0.050)  # m, radial, tangential, vertical extent of the bracket
CARRIAGE_OFFSET = 0.045   # m, bracket centre radially outward of the pivot
RAIL_SIZE = (0.020, 0.040)  # m, radial, tangential
RAIL_OFFSET = 0.075       # m
RAIL_MARGIN = 0.060       # m beyond the motor stroke
BASE_WIDTH, BASE_THICK = 0.060, 0.020
BALL_RADIUS = 0.005       # m, the reference balls m_i, s_i (and the scene's ref balls)
BALL_S_OFFSET = 0.035     # m, ball s_i from the pivot on runner i, perpendicular to the leg (runner x)


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """Physics settings written into the MJCF (the documented defaults of the simulator).

    Attributes
    ----------
    timestep : s
    integrator : ``"discrete"`` (default), ``"Euler"``, ``"implicitfast"``, ``"implicit"``, ``"RK4"``.
        ``discrete`` (MuJoCo's implicit-in-position step) keeps the stiff parts stable at 1 ms: the
        elastic frame's hub modes at 1.2..1.8 kHz (on which Euler, implicitfast and RK4 diverge
        at 1 ms, measured on the prototype) and loops stiffer than 2 timesteps (``eq_solref``). Measured
        with the machine file's masses (a 3.65 kg frame; ``tests/test_sim_dynamic.py``), the
        loops' largest violation: on the 80 mm line at 10 mm/s 8.8e-9 m (Euler with solref 0.002,
        the fastest the explicit step allows: 2.5e-8 m), on the 30 points at 0.1 m/s 2.8e-8 m
        (Euler: 1.03e-7 m); implicitfast, which applies the servo's damping after the constraint
        solve, lets it reach ~8e-6 m.
    eq_solref, eq_solimp :
        solref (timeconst s, dampratio) and solimp of the three ``connect`` loops: stiff,
        with dmin = dmax = 0.9999 (MuJoCo clamps dmax there); dmin 0.99 left ~1e-6 m. The
        explicit integrators clamp timeconst at 2 timesteps (0.002 s at 1 ms).
    motor_kp : N/m, motor_kv : N s/m
        Position servo of each motor: about critically damped for the drive and carriage
        (2 sqrt(kp m) ~ 940 N s/m), kv dt / m ~ 0.9 keeps an explicit Euler step stable. The sag
        under gravity is ~m g / kp (tens of um): dynamic runs are not the quasi-static truth.
    armature : kg, reflected inertia of each motor's drive (on the motor slide).
    gravity : m/s^2 (z component)

    The masses are the machine file's (``[frame.*]``, ``[parts]``: :attr:`kinematics.Geometry.physics`),
    not settings.
    runner_frictionloss : N, runner_damping : N s/m
        Coulomb (MuJoCo ``frictionloss``) and viscous (``damping``, integrated implicitly by
        Euler) friction of each leg sliding in its runner block; 0 by default.
    friction_solref, friction_solimp :
        The friction rows' solref (timeconst s, dampratio) and solimp. MuJoCo's friction is soft:
        under a steady force below the limit a stuck joint creeps at ``v ~ R f / b`` (R from
        the impedance); an impedance of 0.9999 makes that relax over ~1e3 s instead of ~5 s.
    frame_frictionloss : N m, frame_damping : N m s/rad
        The spherical joints' Coulomb and viscous friction, all three together: the carriages do
        not turn, so each joint turns with the frame; their torques act on the frame's three
        rotational DOFs (MuJoCo's per-DOF friction: a box, about the frame's own axes, where a
        joint's is a disc) and go to the rails; 0 by default.
    solver_tolerance :
        MuJoCo's constraint solver's ``opt.tolerance`` (its default 1e-8; the dynamic twin's from
        the machine file: stopped early, the solver leaves the frictions' forces wrong while the
        machine creeps to rest).
    servo_mass : kg
        The mass each motor's loop is tuned on (:meth:`from_geometry`); 0: not a tuned servo.
    structural_damping :
        The elastic frame's structural damping ratio in dynamic runs (``[frame.damping]``;
        :class:`sim.dynamics.FrameSprings`: the hinges' damping ``beta k``, stiffness-proportional,
        ``beta = 2 zeta / w1`` with ``w1`` the closed-form frame's first frequency at home); 0 by default.
    feedforward : bool
        The command carries the plan's velocity and acceleration (times ``servo_mass``) and the
        static load at the start (:func:`sim.dynamics.servo_commands`); the position
        actuators' control range is lifted so the offset command is not clipped.
    """

    timestep: float = 0.001
    integrator: str = "discrete"
    eq_solref: tuple = (0.0002, 1.0)
    eq_solimp: tuple = (0.9999, 0.9999, 0.001, 0.5, 2.0)
    motor_kp: float = 2.0e5
    motor_kv: float = 1.0e3
    armature: float = 0.5
    gravity: float = -9.81
    runner_frictionloss: float = 0.0
    runner_damping: float = 0.0
    friction_solref: tuple = (0.02, 1.0)
    friction_solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    servo_mass: float = 0.0
    feedforward: bool = False
    frame_frictionloss: float = 0.0
    frame_damping: float = 0.0
    solver_tolerance: float = 1e-8
    structural_damping: float = 0.0

    def moving_mass(self, geometry: Geometry) -> float:
        """The mass on each motor slide in a vertical motion of the frame (kg): this armature and
        the machine file's carriage, runner and a third of the frame (:attr:`Geometry.physics`)."""
        p = geometry.physics
        return self.armature + p.carriage_mass + p.runner_mass + p.frame_mass / 3.0

    @classmethod
    def from_geometry(cls, geometry: Geometry, *, friction: bool = True, **overrides) -> "ModelSettings":
        """The dynamic twin's settings from the machine file's ``[dynamics]``
        (:class:`kinematics.Dynamics`): integrator and timestep, the loops' solref/solimp, the
        servo tuned to its bandwidth and damping on :meth:`moving_mass`, the armature, the
        runners' and the spherical joints' friction (``friction=False``: none), the frame's
        structural damping (``[frame.damping]``) and the feedforward; ``overrides`` replace fields afterwards (e.g. ``timestep``)."""
        from .exceptions import SimInputError

        dyn = geometry.dynamics
        if dyn is None:
            raise SimInputError(f"the machine file of {geometry.name!r} has no [dynamics] section")
        i, f = dyn.integration, dyn.friction
        base = cls(timestep=i.timestep, integrator=i.integrator, eq_solref=(i.loop_timeconst, 1.0),
                   eq_solimp=(i.loop_impedance, i.loop_impedance, 0.001, 0.5, 2.0), armature=dyn.servo.armature,
                   runner_frictionloss=f.runner_coulomb if friction else 0.0,
                   runner_damping=f.runner_viscous if friction else 0.0,
                   friction_solref=(i.friction_timeconst, 1.0),
                   frame_frictionloss=3.0 * f.joint_coulomb if friction else 0.0,
                   frame_damping=3.0 * f.joint_viscous if friction else 0.0,
                   friction_solimp=(i.loop_impedance, i.loop_impedance, 0.001, 0.5, 2.0),
                   feedforward=dyn.servo.feedforward, solver_tolerance=i.solver_tolerance,
                   structural_damping=geometry.physics.structural_damping_ratio)
        mass = base.moving_mass(geometry)
        kp, kv = dyn.servo.gains(mass)
        return dataclasses.replace(base, **{"motor_kp": kp, "motor_kv": kv, "servo_mass": mass, **overrides})


def _f(x) -> str:
    v = float(x)
    if v == 0.0:
        return "0"
    text = repr(v)  # the shortest text that reads back as the same double
    return text[:-2] if text.endswith(".0") else text


def _v(a) -> str:
    return " ".join(_f(x) for x in np.ravel(a))


def _radial(g: Geometry, i: int) -> np.ndarray:
    p = g.pivot_home[i, :2]
    return np.array([p[0], p[1], 0.0]) / np.linalg.norm(p)


def _frame_pose(g: Geometry):
    pose = home_pose(g)
    return pose.tip, rotation_to_quat(pose.rotation), pose.lengths


def meshes(geometry: Geometry) -> dict:
    """The machine's meshes in their part frames as binary STL, by asset name: trimesh's annuli and
    boxes and its STL export, made in numpy (:mod:`sim._meshes`, the same bytes; no trimesh import)."""
    tube = geometry.physics.legs  # the machine file's leg tubes: section and extent from the apex
    s0, s1 = tube.extent
    r_out = tube.outer_diameter / 2
    v, f = _meshes.annulus(r_out - tube.wall, r_out, s1 - s0, 24)
    leg = _meshes.stl(v + np.array([0.0, 0.0, (s0 + s1) / 2]), f)
    runner = _meshes.stl(*_meshes.annulus(r_out + 0.001, r_out + 0.001 + RUNNER_WALL, 2 * RUNNER_HALF, 24))
    carriage = _meshes.stl(*_meshes.box(CARRIAGE_SIZE))
    lo, hi = geometry.motor_stroke
    rail_len = hi - lo + 2 * RAIL_MARGIN
    rail = _meshes.stl(*_meshes.box((RAIL_SIZE[0], RAIL_SIZE[1], rail_len)))
    radius = float(np.mean(np.linalg.norm(geometry.pivot_home[:, :2], axis=1)))
    r_in = radius + RAIL_OFFSET - BASE_WIDTH / 2
    base = _meshes.stl(*_meshes.annulus(r_in, r_in + BASE_WIDTH, BASE_THICK, 48))
    return {"leg": leg, "runner": runner, "carriage": carriage, "rail": rail, "base": base}


def _base_z(g: Geometry) -> float:
    return float(np.min(g.pivot_home[:, 2]) - g.physics.guide_anchor - BASE_THICK / 2)


def machine_xml(geometry: Geometry, settings: ModelSettings = ModelSettings()) -> str:
    """The MJCF text of the machine (``tetracmm.xml``)."""
    s = settings
    tip, fquat, lengths = _frame_pose(geometry)
    phys = geometry.physics
    leg_root_check(geometry)
    mass = mass_properties(geometry)
    h = phys.hub.radius
    k_home, ref_home = home_springs(geometry, s.gravity)
    bearing_k = elastic_legs(geometry).bearing_stiffness
    lo, hi = geometry.motor_stroke
    out = [
        f'<!-- tetracmm: {geometry.name}. Generated by sim/mjcf.py from models/machine.toml; do not edit. -->',
        '<mujoco model="tetracmm">',
        '  <compiler angle="radian" meshdir="assets" autolimits="true" inertiafromgeom="false"/>',
        f'  <option timestep="{_f(s.timestep)}" integrator="{s.integrator}" gravity="0 0 {_f(s.gravity)}"/>',
        '',
        '  <default>',
        '    <default class="tetracmm">',
        '      <geom contype="0" conaffinity="0" group="2" material="metal"/>',
        '      <site group="4" size="0.002"/>',
        f'      <equality solref="{_v(s.eq_solref)}" solimp="{_v(s.eq_solimp)}"/>',
        '      <default class="motor">',
        f'        <joint type="slide" armature="{_f(s.armature)}" damping="0"/>',
        f'        <position kp="{_f(s.motor_kp)}" kv="{_f(s.motor_kv)}" ctrlrange="{_f(lo)} {_f(hi)}"/>',
        '      </default>',
        '      <default class="runner">',
        '        <joint type="slide" axis="0 0 1" damping="0"/>',
        '        <geom material="runner"/>',
        '      </default>',
        '      <default class="laser">',
        '        <site group="3" size="0.001" rgba="1 0 0 1"/>',
        '      </default>',
        '      <default class="reflector">',
        f'        <geom type="cylinder" size="{_f(REFLECTOR_RADIUS)} {_f(REFLECTOR_HALF)}" material="reflector"/>',
        '      </default>',
        '    </default>',
        '  </default>',
        '',
        '  <asset>',
        '    <material name="metal" rgba="0.62 0.64 0.68 1"/>',
        '    <material name="frame" rgba="0.85 0.55 0.20 1"/>',
        '    <material name="runner" rgba="0.20 0.35 0.65 1"/>',
        '    <material name="reflector" rgba="0.9 0.9 0.2 1"/>',
        '    <material name="ball" rgba="0.95 0.95 0.95 1"/>',
    ]
    for name in ("base", "rail", "carriage", "runner", "leg"):
        out.append(f'    <mesh name="{name}" file="{name}.stl"/>')
    out += ['  </asset>', '', '  <worldbody>']
    zb = _base_z(geometry)
    out.append(f'    <geom name="base" class="tetracmm" type="mesh" mesh="base" pos="0 0 {_f(zb)}"/>')
    for i, leg in enumerate(LEGS):
        rad = _radial(geometry, i)
        yaw = math.atan2(rad[1], rad[0])
        zq = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        rail_c = geometry.pivot_home[i] + RAIL_OFFSET * rad + [0, 0, (lo + hi) / 2]
        out.append(f'    <geom name="rail_{leg}" class="tetracmm" type="mesh" mesh="rail" '
                   f'pos="{_v(rail_c)}" quat="{_v(zq)}"/>')
    for i, leg in enumerate(LEGS):
        rad = _radial(geometry, i)
        yaw = math.atan2(rad[1], rad[0])
        zq = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        axis = geometry.motor_direction[i] / np.linalg.norm(geometry.motor_direction[i])
        out += [
            f'    <body name="carriage_{leg}" childclass="tetracmm" pos="{_v(geometry.pivot_home[i])}">',
            f'      <inertial pos="{_v(CARRIAGE_OFFSET * rad)}" mass="{_f(phys.carriage_mass)}" '
            f'diaginertia="1e-3 1e-3 1e-3"/>',
            f'      <joint name="motor_{leg}" class="motor" axis="{_v(axis)}"/>',
            f'      <geom name="carriage_{leg}" type="mesh" mesh="carriage" pos="{_v(CARRIAGE_OFFSET * rad)}" '
            f'quat="{_v(zq)}"/>',
            f'      <geom name="housing_{leg}" type="sphere" size="0.014"/>',
            f'      <geom name="ball_m_{leg}" type="sphere" size="{_f(BALL_RADIUS)}" material="ball" '
            f'pos="{_v(ball_m_offsets(geometry)[i])}"/>',
            f'      <site name="pivot_{leg}" pos="0 0 0"/>',
            '    </body>',
        ]
    out += [
        f'    <body name="frame" childclass="tetracmm" pos="{_v(tip)}" quat="{_v(fquat)}">',
        '      <freejoint name="frame"/>',
        f'      <inertial pos="{_v(mass.hub_com)}" mass="{_f(mass.hub_mass)}" fullinertia="{_v(mass.hub_inertia)}"/>',
        '      <geom name="hub" type="sphere" size="0.012" material="frame"/>',
        '      <geom name="probe" type="sphere" size="0.0015" material="ball"/>',
        '      <site name="tip" pos="0 0 0" size="0.003" group="3" rgba="0 1 0 1"/>',
    ]
    for i, leg in enumerate(LEGS):
        q = quat_z_to(geometry.leg_directions[i])
        setback = geometry.physics.laser_setback
        t0 = float(geometry.dead_distance[i]) - setback
        if not 0 < t0 < float(geometry.leg_length_limits[0]) - setback:
            raise ConfigError("lasers.dead_distance_m",
                              f"dead distance {geometry.dead_distance[i]} m of leg {leg} leaves no room for the laser "
                              f"(set-back {setback} m, l_min {geometry.leg_length_limits[0]} m)")
        out += [
            f'      <body name="leg_{leg}" quat="{_v(q)}">',
            f'        <inertial pos="0 0 {_f(mass.leg_com_z)}" mass="{_f(mass.leg_mass)}" '
            f'diaginertia="{_v(mass.leg_inertia)}"/>',
        ]
        out += [f'        <joint name="{BEND_JOINTS.format(leg=leg, axis=ax)}" type="hinge" pos="0 0 {_f(h)}" '
                f'axis="{_v(axis)}" stiffness="{_f(k_home[i])}" springref="{_f(ref_home[i, c])}"/>'
                for c, (ax, axis, _) in enumerate(HINGE_AXES)]
        out += [
            f'        <geom name="leg_{leg}" type="mesh" mesh="leg" material="frame"/>',
            f'        <geom name="reflector_{leg}" class="reflector" pos="0 0 {_f(t0 - REFLECTOR_HALF)}"/>',
            f'        <body name="runner_{leg}" pos="0 0 {_f(lengths[i])}">',
            f'          <inertial pos="0 0 0" mass="{_f(phys.runner_mass)}" diaginertia="{_v([phys.runner_inertia] * 3)}"/>',
            f'          <joint name="slide_{leg}" class="runner"/>',
        ]
        if bearing_k > 0:
            out += [f'          <joint name="{BEARING_JOINTS.format(leg=leg, axis=ax)}" type="slide" axis="{_v(axis)}" '
                    f'stiffness="{_f(bearing_k)}"/>' for ax, axis, _ in HINGE_AXES]
        out += [
            f'          <geom name="runner_{leg}" class="runner" type="mesh" mesh="runner"/>',
            f'          <site name="runner_pivot_{leg}" pos="0 0 0"/>',
            f'          <geom name="ball_s_{leg}" type="sphere" size="{_f(BALL_RADIUS)}" material="ball" '
            f'pos="{_f(BALL_S_OFFSET)} 0 0"/>',
            f'          <site name="laser_origin_{leg}" class="laser" pos="0 0 {_f(-geometry.physics.laser_setback)}" quat="0 1 0 0"/>',
            '        </body>',
            '      </body>',
        ]
    out += ['    </body>', '  </worldbody>', '', '  <equality>']
    for leg in LEGS:
        out.append(f'    <connect name="spherical_{leg}" class="tetracmm" site1="runner_pivot_{leg}" '
                   f'site2="pivot_{leg}"/>')
    out += ['  </equality>', '', '  <actuator>']
    for leg in LEGS:
        out.append(f'    <position name="motor_{leg}" class="motor" joint="motor_{leg}"/>')
    out += ['  </actuator>', '', '  <sensor>']
    for leg in LEGS:
        out.append(f'    <jointpos name="encoder_{leg}" joint="motor_{leg}"/>')
    for leg in LEGS:
        out.append(f'    <rangefinder name="laser_{leg}" site="laser_origin_{leg}"/>')
    out.append('    <framepos name="tip" objtype="site" objname="tip"/>')
    out += ['  </sensor>', '', '  <keyframe>',
            '    <!-- qpos is the reference configuration qpos0: every body is written at home -->',
            '    <key name="home" ctrl="0 0 0"/>', '  </keyframe>', '</mujoco>', '']
    return "\n".join(out)


def ball_m_offsets(geometry: Geometry) -> np.ndarray:
    """Centres of the balls m_i on the motor brackets relative to the pivots (3, 3) m (§5.4):
    radially outward of the pivot, on the carriage (they move with the motor)."""
    return np.stack([(CARRIAGE_OFFSET + CARRIAGE_SIZE[0] / 2 + BALL_RADIUS) * _radial(geometry, i) for i in range(3)])


def ball_s_offsets(geometry: Geometry) -> np.ndarray:
    """Centres of the balls s_i on the runner blocks relative to the pivots, in the frame's body
    coordinates (3, 3) m: ``BALL_S_OFFSET`` along runner i's x, so s_i turns with the frame
    about the pivot (a sphere fit of its positions gives p_i, §5.4)."""
    return np.stack([quat_to_matrix(quat_z_to(geometry.leg_directions[i])) @ np.array([BALL_S_OFFSET, 0.0, 0.0])
                     for i in range(3)])


def reference_balls(geometry: Geometry) -> dict:
    """The scene's static reference balls, name -> centre (3,) m: ``ref_O`` midway between base
    points a and b on the base (the paper's ball O, §5.3) and ``ref_1..3`` under the motors."""
    zb = _base_z(geometry) + BASE_THICK / 2 + 0.010
    radius = float(np.mean(np.linalg.norm(geometry.pivot_home[:, :2], axis=1))) + RAIL_OFFSET
    mid_ab = 0.5 * (_radial(geometry, 0) + _radial(geometry, 1))
    balls = {"ref_O": radius * mid_ab / np.linalg.norm(mid_ab)}
    balls.update({f"ref_{k + 1}": radius * _radial(geometry, k) for k in range(3)})
    return {k: np.array([v[0], v[1], zb]) for k, v in balls.items()}


def scene_xml(geometry: Geometry) -> str:
    """The MJCF text of the scene (``scene.xml``): the machine, a floor, a light, and the
    reference balls of :func:`reference_balls` (static, for the master CMM)."""
    floor = _base_z(geometry) - BASE_THICK / 2 - 0.15
    balls = list(reference_balls(geometry).items())
    out = [
        '<!-- tetracmm scene. Generated by sim/mjcf.py; do not edit. -->',
        '<mujoco model="tetracmm scene">',
        '  <include file="tetracmm.xml"/>',
        '  <statistic center="0 0 -0.2" extent="0.9"/>',
        '  <visual>',
        '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
        '    <global azimuth="120" elevation="-20"/>',
        '  </visual>',
        '  <asset>',
        '    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>',
        '    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" '
        'rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>',
        '    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>',
        '  </asset>',
        '  <worldbody>',
        '    <light name="top" pos="0 0 1.5" directional="true"/>',
        f'    <geom name="floor" size="0 0 0.05" pos="0 0 {_f(floor)}" type="plane" material="groundplane" '
        'contype="0" conaffinity="0"/>',
    ]
    for name, p in balls:
        out.append(f'    <geom name="{name}" type="sphere" size="{_f(BALL_RADIUS)}" pos="{_v(p)}" '
                   'material="ball" contype="0" conaffinity="0"/>')
    out += ['  </worldbody>', '</mujoco>', '']
    return "\n".join(out)


def generated_files(geometry: Geometry | None = None, settings: ModelSettings = ModelSettings()) -> dict:
    """Every generated file as ``{path relative to models/tetracmm: bytes}``."""
    geometry = load_geometry() if geometry is None else geometry
    files = {"tetracmm.xml": machine_xml(geometry, settings).encode(), "scene.xml": scene_xml(geometry).encode()}
    for name, data in meshes(geometry).items():
        files[f"assets/{name}.stl"] = data
    return files


def write_model(directory: str | Path = MODEL_DIR, geometry: Geometry | None = None,
                settings: ModelSettings = ModelSettings()) -> list[Path]:
    """Write the generated model into ``directory``; returns the paths written."""
    d = Path(directory)
    written = []
    for rel, data in generated_files(geometry, settings).items():
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
        written.append(p)
    return written


if __name__ == "__main__":
    for path in write_model():
        print(path)
