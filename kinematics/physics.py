"""The machine's physics beyond its geometry, from ``models/machine.toml``: materials and sections.

What the analytic model of the paper leaves out and the virtual machine holds (issue 10): the
elastic frame (leg tubes, hub, probe stylus, structural damping), the bearings' stiffness, the
moving parts' masses, and the thermal expansion coefficients of every part
with the reference temperature. Every value is a documented choice in the machine file (the
paper gives none). Parsed and validated here (:func:`physics_from_dict`), written back by
:func:`physics_to_toml`, held by :attr:`kinematics.Geometry.physics`.

Sections (SI; a key's unit is in its name)::

    [frame.legs]    material, youngs_modulus_Pa, density_kg_m3, outer_diameter_m, wall_m,
                    cte_per_K, extent_m (tube ends from the apex along the leg),
                    youngs_modulus_epsilon_rel, wall_epsilon_m (the error model's elastic terms:
                    epsilon of the tubes' modulus, relative, and of their wall, m)
    [frame.hub]     material, radius_m (apex -> leg root), mass_kg, com_m, cte_per_K
    [frame.stylus]  material, mass_kg, com_m, cte_per_K
    [frame.damping] structural_damping_ratio
    [bearings]      enabled, runner_radial_stiffness_N_m, joint_radial_stiffness_N_m
    [parts]         runner_mass_kg, runner_inertia_kg_m2, carriage_mass_kg, laser_setback_m (laser origin below the
                    pivot along the leg), guide_anchor_m (the guides' fixed end on the base,
                    below the pivots' home height)
    [thermal]       reference_temperature_K, base_cte_per_K, guide_cte_per_K,
                    laser_mount_cte_per_K, offset_epsilon_K, gradient_epsilon_K_per_m (the
                    error model's thermal terms: epsilon of the temperature offset from the
                    reference and of each component of its gradient)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

from .exceptions import ConfigError
from .lookup import lookup

__all__ = ["LegTubes", "Hub", "Stylus", "Bearings", "Thermal", "Physics", "physics_from_dict",
           "physics_to_toml", "PHYSICS_SECTIONS"]

#: machine-file sections (and sub-tables) owned by this module
PHYSICS_SECTIONS = {
    "frame.legs": {"material", "youngs_modulus_Pa", "density_kg_m3", "outer_diameter_m", "wall_m", "cte_per_K",
                   "extent_m", "youngs_modulus_epsilon_rel", "wall_epsilon_m"},
    "frame.hub": {"material", "radius_m", "mass_kg", "com_m", "cte_per_K"},
    "frame.stylus": {"material", "mass_kg", "com_m", "cte_per_K"},
    "frame.damping": {"structural_damping_ratio"},
    "bearings": {"enabled", "runner_radial_stiffness_N_m", "joint_radial_stiffness_N_m"},
    "parts": {"runner_mass_kg", "runner_inertia_kg_m2", "carriage_mass_kg", "laser_setback_m", "guide_anchor_m"},
    "thermal": {"reference_temperature_K", "base_cte_per_K", "guide_cte_per_K", "laser_mount_cte_per_K",
                "offset_epsilon_K", "gradient_epsilon_K_per_m"},
}


def _number(data: Mapping, dotted: str, *, positive: bool = False, nonnegative: bool = False,
            finite: bool = True) -> float:
    node = lookup(data, dotted)
    if isinstance(node, bool) or not isinstance(node, (int, float)) or (finite and not math.isfinite(node)):
        raise ConfigError(dotted, f"expected a finite number, got {node!r}")
    v = float(node)
    if positive and not v > 0:
        raise ConfigError(dotted, f"must be > 0, got {v}")
    if nonnegative and not v >= 0:
        raise ConfigError(dotted, f"must be >= 0, got {v}")
    return v


def _vector(data: Mapping, dotted: str, n: int) -> tuple:
    node = lookup(data, dotted)
    try:
        a = np.array(node, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(dotted, f"expected {n} numbers, got {node!r}") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ConfigError(dotted, f"expected {n} finite numbers, got {node!r}")
    return tuple(float(v) for v in a)


def _text(data: Mapping, dotted: str, default: str = "") -> str:
    node = lookup(data, dotted, default=default)
    if not isinstance(node, str):
        raise ConfigError(dotted, f"expected a string, got {node!r}")
    return node


@dataclasses.dataclass(frozen=True)
class LegTubes:
    """The three legs: equal circular tubes (SI), validated on construction.

    ``youngs_modulus`` Pa (> 0), ``density`` kg/m^3 (>= 0; 0: weightless), ``outer_diameter``
    m (> 0), ``wall`` m (0 < wall < D/2: a solid rod is not a tube), ``cte`` 1/K, ``extent``
    (s0, s1) m: the tube's ends measured from the apex along the leg (it runs past the runner:
    an overhang). ``youngs_modulus_epsilon`` (relative, >= 0) and ``wall_epsilon`` (m, >= 0, < wall):
    the epsilons (3 sigma for a normal table) of the modulus and the wall the machine file states,
    the elastic terms of ``errors.InputModel.from_table(..., sources="all")``.
    """

    youngs_modulus: float
    density: float
    outer_diameter: float
    wall: float
    cte: float = 0.0
    extent: tuple = (0.0, 0.6)
    material: str = ""
    youngs_modulus_epsilon: float = 0.0
    wall_epsilon: float = 0.0

    def __post_init__(self):
        for key, v, strict in (("youngs_modulus_Pa", self.youngs_modulus, True),
                               ("density_kg_m3", self.density, False),
                               ("outer_diameter_m", self.outer_diameter, True), ("wall_m", self.wall, True),
                               ("cte_per_K", self.cte, False)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or \
                    (key != "cte_per_K" and (v <= 0 if strict else v < 0)):
                raise ConfigError(f"frame.legs.{key}", f"must be {'>' if strict else '>='} 0 and finite, got {v!r}")
        if not self.wall < self.outer_diameter / 2:
            raise ConfigError("frame.legs.wall_m", f"must be < the outer radius {self.outer_diameter / 2} m, "
                              f"got {self.wall!r}")
        for key, v in (("youngs_modulus_epsilon_rel", self.youngs_modulus_epsilon),
                       ("wall_epsilon_m", self.wall_epsilon)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"frame.legs.{key}", f"must be >= 0 and finite, got {v!r}")
        if not self.youngs_modulus_epsilon < 1.0:
            raise ConfigError("frame.legs.youngs_modulus_epsilon_rel",
                              f"must be < 1 (a relative error), got {self.youngs_modulus_epsilon!r}")
        if not self.wall_epsilon < self.wall:
            raise ConfigError("frame.legs.wall_epsilon_m", f"must be < the wall {self.wall} m, "
                              f"got {self.wall_epsilon!r}")
        ext = tuple(float(v) for v in self.extent)
        if len(ext) != 2 or not (0.0 <= ext[0] < ext[1] and math.isfinite(ext[1])):
            raise ConfigError("frame.legs.extent_m", f"need 0 <= s0 < s1, got {list(self.extent)}")
        object.__setattr__(self, "extent", ext)

    @property
    def inner_diameter(self) -> float:
        return self.outer_diameter - 2.0 * self.wall

    @property
    def area(self) -> float:
        """Cross-section, m^2."""
        return math.pi * (self.outer_diameter ** 2 - self.inner_diameter ** 2) / 4.0

    @property
    def second_moment(self) -> float:
        """I = pi (D^4 - d^4) / 64, m^4."""
        return math.pi * (self.outer_diameter ** 4 - self.inner_diameter ** 4) / 64.0

    @property
    def bending_stiffness(self) -> float:
        """EI, N m^2."""
        return self.youngs_modulus * self.second_moment

    @property
    def mass_per_length(self) -> float:
        """kg/m."""
        return self.density * self.area

    @property
    def mass(self) -> float:
        """One tube, kg."""
        return self.mass_per_length * (self.extent[1] - self.extent[0])


@dataclasses.dataclass(frozen=True)
class Hub:
    """The rigid hub at the apex into which the legs are fixed; ``radius`` m from the apex to
    each leg's root along the leg; ``com`` (3,) m in the frame's body coordinates."""

    material: str
    radius: float
    mass: float
    com: tuple
    cte: float


@dataclasses.dataclass(frozen=True)
class Stylus:
    """The probe body and stylus below the hub (rides with it; its own bending is the probe
    error ep, not the frame's)."""

    material: str
    mass: float
    com: tuple
    cte: float


@dataclasses.dataclass(frozen=True)
class Bearings:
    """Radial stiffness (N/m) at the runner point, perpendicular to the leg, of the runner block
    and the spherical joint; ``enabled`` False: rigid bearings."""

    enabled: bool
    runner_radial_stiffness: float
    joint_radial_stiffness: float

    @property
    def compliance(self) -> float:
        """The two in series, m/N (0 when disabled)."""
        if not self.enabled:
            return 0.0
        return 1.0 / self.runner_radial_stiffness + 1.0 / self.joint_radial_stiffness


@dataclasses.dataclass(frozen=True)
class Thermal:
    """Reference temperature (K) and the expansion coefficients (1/K) of the base, the motor
    guides and the laser mounts (the legs', hub's and stylus' are theirs); the epsilons (the
    error model's ``epsilon``, 3 sigma for a normal table) of the temperature's offset from the
    reference (K) and of each component of its gradient (K/m), the thermal terms of
    ``errors.InputModel.from_table(..., sources="all")``."""

    reference_temperature: float
    base_cte: float
    guide_cte: float
    laser_mount_cte: float
    offset_epsilon: float = 0.0
    gradient_epsilon: float = 0.0


@dataclasses.dataclass(frozen=True)
class Physics:
    """Everything physical of the machine file beyond the geometry (see the module docstring)."""

    legs: LegTubes
    hub: Hub
    stylus: Stylus
    structural_damping_ratio: float
    bearings: Bearings
    runner_mass: float
    runner_inertia: float
    carriage_mass: float
    laser_setback: float
    guide_anchor: float
    thermal: Thermal

    @property
    def frame_mass(self) -> float:
        """Hub, stylus and the three tubes, kg."""
        return self.hub.mass + self.stylus.mass + 3.0 * self.legs.mass


def physics_from_dict(data: Mapping) -> Physics:
    """The :class:`Physics` of a parsed machine file; a missing, unknown or bad key raises
    :class:`ConfigError` naming it."""
    for section, keys in PHYSICS_SECTIONS.items():
        node = lookup(data, section, default={})
        if not isinstance(node, Mapping):
            raise ConfigError(section, f"expected a table, got {node!r}")
        for k in node:
            if k not in keys:
                raise ConfigError(f"{section}.{k}", f"unknown key; expected one of {sorted(keys)}")
    legs = LegTubes(material=_text(data, "frame.legs.material"),
                    youngs_modulus=_number(data, "frame.legs.youngs_modulus_Pa"),
                    density=_number(data, "frame.legs.density_kg_m3"),
                    outer_diameter=_number(data, "frame.legs.outer_diameter_m"),
                    wall=_number(data, "frame.legs.wall_m"), cte=_number(data, "frame.legs.cte_per_K"),
                    extent=_vector(data, "frame.legs.extent_m", 2),
                    youngs_modulus_epsilon=_number(data, "frame.legs.youngs_modulus_epsilon_rel", nonnegative=True),
                    wall_epsilon=_number(data, "frame.legs.wall_epsilon_m", nonnegative=True))
    ext = legs.extent
    hub = Hub(material=_text(data, "frame.hub.material"),
              radius=_number(data, "frame.hub.radius_m", nonnegative=True),
              mass=_number(data, "frame.hub.mass_kg", positive=True),
              com=_vector(data, "frame.hub.com_m", 3), cte=_number(data, "frame.hub.cte_per_K"))
    if not hub.radius < ext[1]:
        raise ConfigError("frame.hub.radius_m", f"the legs' roots ({hub.radius} m) must lie inside the tubes "
                          f"(which end {ext[1]} m from the apex)")
    stylus = Stylus(material=_text(data, "frame.stylus.material"),
                    mass=_number(data, "frame.stylus.mass_kg", nonnegative=True),
                    com=_vector(data, "frame.stylus.com_m", 3), cte=_number(data, "frame.stylus.cte_per_K"))
    damping = _number(data, "frame.damping.structural_damping_ratio", nonnegative=True)
    enabled = (data.get("bearings") or {}).get("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError("bearings.enabled", f"expected true or false, got {enabled!r}")
    bearings = Bearings(enabled=enabled,
                        runner_radial_stiffness=_number(data, "bearings.runner_radial_stiffness_N_m", positive=True),
                        joint_radial_stiffness=_number(data, "bearings.joint_radial_stiffness_N_m", positive=True))
    thermal = Thermal(reference_temperature=_number(data, "thermal.reference_temperature_K", positive=True),
                      base_cte=_number(data, "thermal.base_cte_per_K"),
                      guide_cte=_number(data, "thermal.guide_cte_per_K"),
                      laser_mount_cte=_number(data, "thermal.laser_mount_cte_per_K"),
                      offset_epsilon=_number(data, "thermal.offset_epsilon_K", nonnegative=True),
                      gradient_epsilon=_number(data, "thermal.gradient_epsilon_K_per_m", nonnegative=True))
    return Physics(legs=legs, hub=hub, stylus=stylus, structural_damping_ratio=damping, bearings=bearings,
                   runner_mass=_number(data, "parts.runner_mass_kg", positive=True),
                   runner_inertia=_number(data, "parts.runner_inertia_kg_m2", positive=True),
                   carriage_mass=_number(data, "parts.carriage_mass_kg", positive=True),
                   laser_setback=_number(data, "parts.laser_setback_m", positive=True),
                   guide_anchor=_number(data, "parts.guide_anchor_m", positive=True),
                   thermal=thermal)


def _f(x) -> str:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return repr(float(a))
    return "[" + ", ".join(repr(float(v)) for v in a) + "]"


def physics_to_toml(p: Physics) -> list:
    """The physics sections as machine-file lines (the inverse of :func:`physics_from_dict`)."""
    q = lambda s: '"' + s.replace('\\', '\\\\').replace('"', '\\"') + '"'  # noqa: E731
    return [
        "[frame.legs]",
        f"material = {q(p.legs.material)}",
        f"youngs_modulus_Pa = {_f(p.legs.youngs_modulus)}",
        f"density_kg_m3 = {_f(p.legs.density)}",
        f"outer_diameter_m = {_f(p.legs.outer_diameter)}",
        f"wall_m = {_f(p.legs.wall)}",
        f"cte_per_K = {_f(p.legs.cte)}",
        f"extent_m = {_f(p.legs.extent)}",
        f"youngs_modulus_epsilon_rel = {_f(p.legs.youngs_modulus_epsilon)}",
        f"wall_epsilon_m = {_f(p.legs.wall_epsilon)}",
        "",
        "[frame.hub]",
        f"material = {q(p.hub.material)}",
        f"radius_m = {_f(p.hub.radius)}",
        f"mass_kg = {_f(p.hub.mass)}",
        f"com_m = {_f(p.hub.com)}",
        f"cte_per_K = {_f(p.hub.cte)}",
        "",
        "[frame.stylus]",
        f"material = {q(p.stylus.material)}",
        f"mass_kg = {_f(p.stylus.mass)}",
        f"com_m = {_f(p.stylus.com)}",
        f"cte_per_K = {_f(p.stylus.cte)}",
        "",
        "[frame.damping]",
        f"structural_damping_ratio = {_f(p.structural_damping_ratio)}",
        "",
        "[bearings]",
        f"enabled = {'true' if p.bearings.enabled else 'false'}",
        f"runner_radial_stiffness_N_m = {_f(p.bearings.runner_radial_stiffness)}",
        f"joint_radial_stiffness_N_m = {_f(p.bearings.joint_radial_stiffness)}",
        "",
        "[parts]",
        f"runner_mass_kg = {_f(p.runner_mass)}",
        f"runner_inertia_kg_m2 = {_f(p.runner_inertia)}",
        f"carriage_mass_kg = {_f(p.carriage_mass)}",
        f"laser_setback_m = {_f(p.laser_setback)}",
        f"guide_anchor_m = {_f(p.guide_anchor)}",
        "",
        "[thermal]",
        f"reference_temperature_K = {_f(p.thermal.reference_temperature)}",
        f"base_cte_per_K = {_f(p.thermal.base_cte)}",
        f"guide_cte_per_K = {_f(p.thermal.guide_cte)}",
        f"laser_mount_cte_per_K = {_f(p.thermal.laser_mount_cte)}",
        f"offset_epsilon_K = {_f(p.thermal.offset_epsilon)}",
        f"gradient_epsilon_K_per_m = {_f(p.thermal.gradient_epsilon)}",
    ]
