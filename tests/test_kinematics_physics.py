"""The machine file's physics sections (kinematics.physics): values, round trip, bad input."""

import copy
import tomllib

import pytest

from kinematics import ConfigError, default_machine_path, geometry_from_dict, load_geometry

DATA = tomllib.loads(default_machine_path().read_text())


def _with(path, value=None, delete=False):
    data = copy.deepcopy(DATA)
    node = data
    *parents, key = path.split(".")
    for p in parents:
        node = node[p]
    if delete:
        del node[key]
    else:
        node[key] = value
    return data


def test_the_nominal_physics_and_derived_values():
    p = load_geometry().physics
    legs = p.legs
    assert legs.inner_diameter == pytest.approx(0.024)
    assert legs.bending_stiffness == pytest.approx(210e9 * 3.141592653589793 * (0.03 ** 4 - 0.024 ** 4) / 64)
    assert legs.mass == pytest.approx(7850 * 3.141592653589793 * (0.03 ** 2 - 0.024 ** 2) / 4 * 0.55)
    assert p.frame_mass == pytest.approx(p.hub.mass + p.stylus.mass + 3 * legs.mass)
    assert p.bearings.compliance == pytest.approx(1 / 5e7 + 1 / 2e7)


def test_physics_round_trips_through_the_machine_file():
    g = load_geometry()
    back = geometry_from_dict(tomllib.loads(g.to_toml()))
    assert back.physics == g.physics


@pytest.mark.parametrize("path, value, key", [
    ("frame.legs.youngs_modulus_Pa", 0.0, "frame.legs.youngs_modulus_Pa"),
    ("frame.legs.youngs_modulus_Pa", -1e9, "frame.legs.youngs_modulus_Pa"),
    ("frame.legs.outer_diameter_m", 0.0, "frame.legs.outer_diameter_m"),
    ("frame.legs.outer_diameter_m", -0.03, "frame.legs.outer_diameter_m"),
    ("frame.legs.wall_m", 0.015, "frame.legs.wall_m"),       # wall = outer radius: a rod
    ("frame.legs.wall_m", 0.02, "frame.legs.wall_m"),        # wall > outer radius
    ("frame.legs.density_kg_m3", -1.0, "frame.legs.density_kg_m3"),
    ("frame.legs.extent_m", [0.6, 0.05], "frame.legs.extent_m"),
    ("frame.legs.colour", "red", "frame.legs.colour"),       # unknown material key
    ("frame.hub.radius_m", 0.7, "frame.hub.radius_m"),
    ("frame.hub.mass_kg", 0.0, "frame.hub.mass_kg"),
    ("bearings.enabled", "yes", "bearings.enabled"),
    ("bearings.runner_radial_stiffness_N_m", 0.0, "bearings.runner_radial_stiffness_N_m"),
    ("thermal.reference_temperature_K", -1.0, "thermal.reference_temperature_K"),
    ("thermal.offset_epsilon_K", -0.5, "thermal.offset_epsilon_K"),  # the error model's thermal terms
    ("thermal.gradient_epsilon_K_per_m", float("nan"), "thermal.gradient_epsilon_K_per_m"),
    ("frame.legs.youngs_modulus_epsilon_rel", -0.01, "frame.legs.youngs_modulus_epsilon_rel"),  # the elastic terms
    ("frame.legs.youngs_modulus_epsilon_rel", 1.0, "frame.legs.youngs_modulus_epsilon_rel"),  # a relative error < 1
    ("frame.legs.wall_epsilon_m", 0.003, "frame.legs.wall_epsilon_m"),  # not below the wall
    ("parts.runner_mass_kg", 0.0, "parts.runner_mass_kg"),
    ("parts.runner_inertia_kg_m2", -1e-4, "parts.runner_inertia_kg_m2"),
])
def test_bad_physics_raises_config_error_naming_the_key(path, value, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as info:
        geometry_from_dict(_with(path, value))
    assert info.value.key == key


@pytest.mark.parametrize("path", ["frame.legs.wall_m", "frame.legs.wall_epsilon_m", "frame.hub.radius_m", "thermal.base_cte_per_K",
                                  "probe.probing_force_N", "parts.laser_setback_m"])
def test_a_missing_physics_key_is_named(path):
    with pytest.raises(ConfigError) as info:
        geometry_from_dict(_with(path, delete=True))
    assert info.value.key == path
