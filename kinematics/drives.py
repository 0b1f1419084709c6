"""The machine's dynamics settings (machine-file section ``[dynamics]``, issue 11): servo, friction,
backlash and the integration of the dynamic twin.

What the quasi-static truth does not need and a moving machine does: the motors' position loop,
Coulomb and viscous friction where the legs slide through the runner blocks and in the
spherical joints, the drives' lost motion, and the time stepping. Every value is a documented
choice in the machine file (the paper gives none); the structural damping of the legs is
``[frame.damping]`` (:mod:`kinematics.physics`). Parsed and validated here
(:func:`parse_dynamics`), written back by :func:`dynamics_toml`, held by
:attr:`kinematics.Geometry.dynamics` (None for a machine file without the section: the dynamic
twin then refuses to run). SI units; a key's unit is in its name::

    [dynamics.servo]            bandwidth_Hz, damping_ratio, armature_kg, feedforward
    [dynamics.runner]           coulomb_N, viscous_N_s_m            (the leg sliding in its runner)
    [dynamics.spherical_joint]  coulomb_N_m, viscous_N_m_s, race_mass_kg, race_radius_m
    [dynamics.backlash]         gap_m                               (each motor's lost motion)
    [dynamics.integration]      integrator, timestep_s, loop_timeconst_s, loop_impedance,
                                friction_timeconst_s, solver_tolerance

The servo is a position loop (PD) on each motor slide: with the moving mass ``m`` it drives
(armature + carriage + runner + the spherical joint's race + a third of the frame) the gains are
``kp = m w^2`` and ``kv = 2 zeta m w`` with ``w = 2 pi bandwidth`` (:meth:`Servo.gains`), a
critically-shaped second-order loop of that bandwidth and damping ratio.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

from .exceptions import ConfigError
from .lookup import lookup

__all__ = ["Servo", "Friction", "Integration", "Dynamics", "parse_dynamics", "dynamics_toml", "DYNAMICS_KEYS",
           "INTEGRATOR_NAMES"]

#: the integrators the dynamic twin accepts (MuJoCo's names)
INTEGRATOR_NAMES = ("Euler", "RK4", "implicit", "implicitfast", "discrete")

#: the section's sub-tables and their keys (for the machine file's unknown-key check)
DYNAMICS_KEYS = {
    "servo": {"bandwidth_Hz", "damping_ratio", "armature_kg", "feedforward"},
    "runner": {"coulomb_N", "viscous_N_s_m"},
    "spherical_joint": {"coulomb_N_m", "viscous_N_m_s", "race_mass_kg", "race_radius_m"},
    "backlash": {"gap_m"},
    "integration": {"integrator", "timestep_s", "loop_timeconst_s", "loop_impedance", "friction_timeconst_s",
                    "solver_tolerance"},
}


@dataclasses.dataclass(frozen=True)
class Servo:
    """Each motor's position loop: ``bandwidth`` Hz (> 0), ``damping_ratio`` (> 0), the drive's
    reflected inertia ``armature`` kg on the motor slide (>= 0), and ``feedforward``: the command
    carries the planned velocity, acceleration and the static load (weight), so that the loop
    only corrects what the plan does not know."""

    bandwidth: float
    damping_ratio: float
    armature: float
    feedforward: bool = True

    def gains(self, moving_mass: float) -> tuple[float, float]:
        """``(kp N/m, kv N s/m)`` of a loop of this bandwidth and damping driving ``moving_mass`` kg."""
        if not (isinstance(moving_mass, (int, float)) and math.isfinite(moving_mass) and moving_mass > 0):
            raise ConfigError("dynamics.servo", f"the moving mass must be > 0 kg, got {moving_mass!r}")
        w = 2.0 * math.pi * self.bandwidth
        return moving_mass * w * w, 2.0 * self.damping_ratio * moving_mass * w


@dataclasses.dataclass(frozen=True)
class Friction:
    """Coulomb and viscous friction: the leg sliding in its runner block (``runner_coulomb`` N,
    ``runner_viscous`` N s/m) and the spherical joint turning (``joint_coulomb`` N m about each
    axis, ``joint_viscous`` N m s/rad); the joint's outer race (``race_mass`` kg, a ring of
    ``race_radius`` m) is the body on the carriage side of the joint in the dynamic twin."""

    runner_coulomb: float
    runner_viscous: float
    joint_coulomb: float
    joint_viscous: float
    race_mass: float
    race_radius: float

    def off(self) -> "Friction":
        """The same joints without friction."""
        return dataclasses.replace(self, runner_coulomb=0.0, runner_viscous=0.0, joint_coulomb=0.0, joint_viscous=0.0)


@dataclasses.dataclass(frozen=True)
class Integration:
    """The dynamic twin's time stepping: MuJoCo ``integrator`` and ``timestep`` s; the loops'
    (welds') soft-constraint time constant ``loop_timeconst`` s and impedance ``loop_impedance``
    (solref, solimp dmin = dmax); ``friction_timeconst`` s of the friction rows (their solref:
    how stiff the stick is); ``solver_tolerance``: MuJoCo's constraint solver stops when its
    relative improvement falls below it (``opt.tolerance``; 0: all its iterations)."""

    integrator: str
    timestep: float
    loop_timeconst: float
    loop_impedance: float
    friction_timeconst: float
    solver_tolerance: float = 1e-8


@dataclasses.dataclass(frozen=True)
class Dynamics:
    """Everything of ``[dynamics]`` (module docstring); ``backlash_gap`` m per motor."""

    servo: Servo
    friction: Friction
    backlash_gap: float
    integration: Integration


def _number(data, dotted, *, positive=False, below=None):
    v = lookup(data, dotted)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(dotted, f"expected a finite number, got {v!r}")
    v = float(v)
    if positive and not v > 0:
        raise ConfigError(dotted, f"must be > 0, got {v}")
    if not positive and not v >= 0:
        raise ConfigError(dotted, f"must be >= 0, got {v}")
    if below is not None and not v < below:
        raise ConfigError(dotted, f"must be < {below}, got {v}")
    return v


def parse_dynamics(data: Mapping) -> Dynamics | None:
    """The :class:`Dynamics` of a parsed machine file (None without a ``[dynamics]`` section); a
    missing, unknown or bad key raises :class:`ConfigError` naming it."""
    section = data.get("dynamics")
    if section is None:
        return None
    if not isinstance(section, Mapping):
        raise ConfigError("dynamics", f"expected a table, got {section!r}")
    for sub, value in section.items():
        if sub not in DYNAMICS_KEYS:
            raise ConfigError(f"dynamics.{sub}", f"unknown table; expected one of {sorted(DYNAMICS_KEYS)}")
        if not isinstance(value, Mapping):
            raise ConfigError(f"dynamics.{sub}", f"expected a table, got {value!r}")
        for k in value:
            if k not in DYNAMICS_KEYS[sub]:
                raise ConfigError(f"dynamics.{sub}.{k}", f"unknown key; expected one of {sorted(DYNAMICS_KEYS[sub])}")
    ff = lookup(data, "dynamics.servo.feedforward")
    if not isinstance(ff, bool):
        raise ConfigError("dynamics.servo.feedforward", f"expected true or false, got {ff!r}")
    servo = Servo(bandwidth=_number(data, "dynamics.servo.bandwidth_Hz", positive=True),
                  damping_ratio=_number(data, "dynamics.servo.damping_ratio", positive=True),
                  armature=_number(data, "dynamics.servo.armature_kg"), feedforward=ff)
    friction = Friction(runner_coulomb=_number(data, "dynamics.runner.coulomb_N"),
                        runner_viscous=_number(data, "dynamics.runner.viscous_N_s_m"),
                        joint_coulomb=_number(data, "dynamics.spherical_joint.coulomb_N_m"),
                        joint_viscous=_number(data, "dynamics.spherical_joint.viscous_N_m_s"),
                        race_mass=_number(data, "dynamics.spherical_joint.race_mass_kg", positive=True),
                        race_radius=_number(data, "dynamics.spherical_joint.race_radius_m", positive=True))
    name = lookup(data, "dynamics.integration.integrator")
    if name not in INTEGRATOR_NAMES:
        raise ConfigError("dynamics.integration.integrator", f"expected one of {list(INTEGRATOR_NAMES)}, got {name!r}")
    step = _number(data, "dynamics.integration.timestep_s", positive=True)
    integration = Integration(integrator=name, timestep=step,
                              loop_timeconst=_number(data, "dynamics.integration.loop_timeconst_s", positive=True),
                              loop_impedance=_number(data, "dynamics.integration.loop_impedance", positive=True,
                                                     below=1.0),
                              friction_timeconst=_number(data, "dynamics.integration.friction_timeconst_s",
                                                         positive=True),
                              solver_tolerance=_number(data, "dynamics.integration.solver_tolerance", below=1.0))
    return Dynamics(servo=servo, friction=friction, backlash_gap=_number(data, "dynamics.backlash.gap_m"),
                    integration=integration)


def _f(x) -> str:
    return repr(float(x))


def dynamics_toml(d: Dynamics | None) -> list:
    """The section as machine-file lines (the inverse of :func:`parse_dynamics`; none for None)."""
    if d is None:
        return []
    s, f, i = d.servo, d.friction, d.integration
    return [
        "", "[dynamics.servo]",
        f"bandwidth_Hz = {_f(s.bandwidth)}", f"damping_ratio = {_f(s.damping_ratio)}",
        f"armature_kg = {_f(s.armature)}", f"feedforward = {'true' if s.feedforward else 'false'}",
        "", "[dynamics.runner]",
        f"coulomb_N = {_f(f.runner_coulomb)}", f"viscous_N_s_m = {_f(f.runner_viscous)}",
        "", "[dynamics.spherical_joint]",
        f"coulomb_N_m = {_f(f.joint_coulomb)}", f"viscous_N_m_s = {_f(f.joint_viscous)}",
        f"race_mass_kg = {_f(f.race_mass)}", f"race_radius_m = {_f(f.race_radius)}",
        "", "[dynamics.backlash]",
        f"gap_m = {_f(d.backlash_gap)}",
        "", "[dynamics.integration]",
        f'integrator = "{i.integrator}"', f"timestep_s = {_f(i.timestep)}",
        f"loop_timeconst_s = {_f(i.loop_timeconst)}", f"loop_impedance = {_f(i.loop_impedance)}",
        f"friction_timeconst_s = {_f(i.friction_timeconst)}", f"solver_tolerance = {_f(i.solver_tolerance)}",
    ]
