"""The elastic frame of the twin: hinge legs whose springs follow the runner (issue 10).

The frame is a rigid hub at the apex with three legs (:mod:`errors.compliance` has its closed
form). In the MJCF each leg body, until now welded to the frame, turns on two hinges
``bend_<leg>_x``, ``bend_<leg>_y`` at its root (``h`` = the hub radius from the apex along the
leg; axes the leg body's x and y, across the leg); optionally its runner yields across the leg
on two slides ``bear_<leg>_x``, ``bear_<leg>_y`` of stiffness ``1 / c_b`` (the bearings: runner
block and spherical joint in series). With ``L`` the runner's distance from the root (its free
length, ``l_home + q_slide - h``), ``[a, b]`` the tube's extent on the cantilever measured from
the root, ``mu`` its mass per length and ``EI`` its bending stiffness, the springs are, at every
configuration::

    jnt_stiffness(bend_i_c) = k_i = 3 EI / L_i
    qpos_spring(bend_i_c)   = theta_ref,ic = c(L_i) g . b_ic,
    c(L) = mu (I(L, a, b) - L^2 (b^2 - a^2) / (6 EI)) / L,   b_ic = R_leg,i (axis_c x z)

(``I`` = :func:`errors.compliance.beam_influence`). The hinge then turns the runner force F and
the tube's own weight into exactly the cantilever's deflection at the runner,
``L^3 / (3 EI) F_b + mu I(L, a, b) g_b`` (Maxwell-Betti: a rigid leg on a hinge weights the
distributed load with x / L, the beam with its deflection shape; the reference corrects the
difference, an internal action between hub and leg that leaves the frame's statics unchanged).
First order exact: weightless, the twin's compliance equals the closed form's to 3e-8 (the 1 N
central differences); about the loaded state to 9.5e-4 and its gravity sag to 8e-4 relative, the
second-order remainder of the deformed geometry (measured at the 30 points,
``tests/test_sim_elastic.py``).

Why hinges (and not legs welded to the hub with transverse springs at the runner, equally
exact quasi-statically): the legs' mass swings about their roots, so the lowest three natural
frequencies matched a 3-D beam FE model's within 0.16, 0.16 and 1.8 % in the prototype of this
realisation (the runner springs: 1.8, 1.8 and 7.6 %, and spurious modes at 168 Hz). In the dynamic
twin (:class:`sim.dynamics.FrameSprings` makes the springs follow the runners in a run) the servo-held
machine's lowest three modes match the coupled closed form with Ritz beam legs within 0.5 %
(``tests/test_dynamics_elastic.py``).

The masses come from the machine file (:attr:`kinematics.Geometry.physics`): the frame body
carries the hub and the stylus at their centre of mass (and any tube inside the hub), each leg
body its tube with a tube's inertia (:func:`mass_properties`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from errors.compliance import FrameModel, beam_influence
from kinematics import Geometry

__all__ = ["ElasticLegs", "elastic_legs", "mass_properties", "MassProperties", "HINGE_AXES", "BEND_JOINTS",
           "BEARING_JOINTS", "FRAMES"]

#: the frame settings of the virtual machine: the legs welded to the hub (the geometric model's
#: machine, today's twin) or on their hinges (the physical machine)
FRAMES = ("rigid", "elastic")
#: hinge axes in the leg body and the direction (leg body) in which each moves the runner point
HINGE_AXES = (("x", (1.0, 0.0, 0.0), (0.0, -1.0, 0.0)), ("y", (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)))
BEND_JOINTS = "bend_{leg}_{axis}"
BEARING_JOINTS = "bear_{leg}_{axis}"


@dataclasses.dataclass(frozen=True)
class ElasticLegs:
    """The legs' springs as functions of the free length (SI).

    Attributes
    ----------
    bending_stiffness : N m^2     EI
    mass_per_length : kg/m        mu
    hub_radius : m                h, apex -> leg root
    beam_part : (2,) m            (a, b): the tube on the cantilever, from the root
    bearing_stiffness : N/m       1 / c_b of the bearing slides (0: no bearing slides)
    frame : FrameModel            the closed form with the same values (bearings as above)
    """

    bending_stiffness: float
    mass_per_length: float
    hub_radius: float
    beam_part: tuple
    bearing_stiffness: float
    frame: FrameModel

    def stiffness(self, free_length):
        """Hinge stiffness 3 EI / L (N m / rad), broadcasting over ``free_length`` (m)."""
        return 3.0 * self.bending_stiffness / np.asarray(free_length, dtype=float)

    def reference_coefficient(self, free_length):
        """c(L) (rad per m/s^2): the spring reference is ``c(L) g . b`` (module docstring)."""
        L = np.asarray(free_length, dtype=float)
        a, b = self.beam_part
        ei = self.bending_stiffness
        return self.mass_per_length * (beam_influence(L, a, b, ei) - L * L * (b * b - a * a) / (6.0 * ei)) / L


def elastic_legs(geometry: Geometry, *, bearings: bool | None = None, gravity=(0.0, 0.0, -9.81)) -> ElasticLegs:
    """The springs of ``geometry``'s frame; ``bearings`` None: as the machine file says."""
    frame = FrameModel.from_geometry(geometry, bearings=bearings, gravity=gravity)
    cb = frame.bearing_compliance
    return ElasticLegs(bending_stiffness=frame.tube.bending_stiffness, mass_per_length=frame.tube.mass_per_length,
                       hub_radius=frame.hub_radius, beam_part=frame.bending_part,
                       bearing_stiffness=1.0 / cb if cb > 0 else 0.0, frame=frame)


@dataclasses.dataclass(frozen=True)
class MassProperties:
    """The frame's bodies from the machine file (SI; body coordinates).

    hub_mass, hub_com (3,), hub_inertia (6,) (xx, yy, zz, xy, xz, yz about hub_com): the frame
    body (hub, stylus, tube inside the hub); leg_mass, leg_com_z (along the leg from the apex),
    leg_inertia (3,) (across, across, along, about the leg's centre of mass): each leg body.
    """

    hub_mass: float
    hub_com: tuple
    hub_inertia: tuple
    leg_mass: float
    leg_com_z: float
    leg_inertia: tuple


def mass_properties(geometry: Geometry) -> MassProperties:
    """The masses of the frame's bodies (module docstring).

    The hub's own rotary inertia is a solid sphere of its mass and of radius ``hub.radius_m``
    (a choice: the machine file gives no hub shape; quasi-static results do not depend on it),
    the stylus a point mass at its centre of mass. A weightless tube (density 0) gets 1e-9 kg
    (MuJoCo needs a mass on a moving body).
    """
    p = geometry.physics
    tube, h = p.legs, p.hub.radius
    s0, s1 = tube.extent
    mu = tube.mass_per_length
    points = [(p.hub.mass, np.asarray(p.hub.com)), (p.stylus.mass, np.asarray(p.stylus.com))]
    inside = mu * max(min(h, s1) - s0, 0.0)  # tube between the apex and the root rides on the hub
    if inside > 0:
        mid = 0.5 * (s0 + min(h, s1))
        points += [(inside, mid * v) for v in geometry.leg_directions]
    mass = sum(m for m, _ in points)
    com = sum(m * r for m, r in points) / mass
    own = 0.4 * p.hub.mass * h * h * np.eye(3)
    inertia = own + sum(m * (np.dot(r - com, r - com) * np.eye(3) - np.outer(r - com, r - com)) for m, r in points)
    a, b = max(s0, h), s1
    m_leg = max(mu * (b - a), 1e-9)
    r2 = (tube.outer_diameter ** 2 + tube.inner_diameter ** 2) / 16.0  # (R^2 + r^2) / 4
    across = m_leg * ((b - a) ** 2 / 12.0 + r2)
    return MassProperties(hub_mass=float(mass), hub_com=tuple(float(v) for v in com),
                          hub_inertia=tuple(float(inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1),
                                                                              (0, 2), (1, 2))),
                          leg_mass=float(m_leg), leg_com_z=0.5 * (a + b),
                          leg_inertia=(float(across), float(across), float(2.0 * m_leg * r2)))


def home_springs(geometry: Geometry, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness (3,) N m/rad and spring references (3, 2) rad of the hinges at home, for the
    MJCF file (the quasi-static solve sets them per configuration)."""
    from kinematics import home_pose

    from .quaternions import quat_to_matrix, quat_z_to

    legs = elastic_legs(geometry, gravity=(0.0, 0.0, gravity))
    pose = home_pose(geometry)
    L = pose.lengths - legs.hub_radius
    coef = legs.reference_coefficient(L)
    g = np.array([0.0, 0.0, gravity])
    ref = np.empty((3, 2))
    for i in range(3):
        r_leg = pose.rotation @ quat_to_matrix(quat_z_to(geometry.leg_directions[i]))
        for c, (_, _, moved) in enumerate(HINGE_AXES):
            ref[i, c] = coef[i] * float(g @ (r_leg @ np.array(moved)))
    return legs.stiffness(L), ref


def leg_root_check(geometry: Geometry) -> None:
    """Every runner must sit beyond the leg root: the hub radius below l_min."""
    from kinematics import ConfigError

    h = geometry.physics.hub.radius
    if not h < float(geometry.leg_length_limits[0]) or not math.isfinite(h):
        raise ConfigError("frame.hub.radius_m", f"the leg roots ({h} m from the apex) must lie below the shortest "
                          f"leg length {float(geometry.leg_length_limits[0])} m")
