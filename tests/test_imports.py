"""What importing the packages and starting the CLI loads (measured by sys.modules, not by time)."""

import json
import os
import subprocess
import sys

import pytest

from scripts.cli import COMMANDS, build_parser

HEAVY = ("scipy", "numba", "llvmlite", "mujoco", "rerun", "trimesh", "matplotlib")


def _modules_after(code: str) -> set:
    """The modules loaded by ``code`` in a fresh interpreter, under the default kernel policy."""
    snippet = code + "\nimport sys, json\nprint(json.dumps(sorted(sys.modules)))"
    env = dict(os.environ, TETRACMM_NUMBA="auto")
    out = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, check=True, env=env)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _top(mods):
    return {m.split(".")[0] for m in mods}


def test_importing_kinematics_and_errors_loads_no_heavy_package():
    mods = _modules_after("import kinematics, errors")
    assert not _top(mods) & set(HEAVY), sorted(_top(mods) & set(HEAVY))


def test_small_trilateration_and_budget_numerics_stay_on_numpy():
    # a few points, the AM and a 200-trial MC: neither scipy nor numba is loaded for them
    mods = _modules_after(
        "import numpy as np, kinematics as k, errors as e\n"
        "g = k.load_geometry(); s = e.NominalState.from_tips(g, k.measuring_points(g))\n"
        "m = e.InputModel.from_table(g, 'design'); am = e.analytic_model(s, m)\n"
        "e.compare(am, e.monte_carlo(s, m, np.random.default_rng(0), trials=200))")
    assert not _top(mods) & set(HEAVY), sorted(_top(mods) & set(HEAVY))


def test_cli_help_imports_no_subcommand_module_and_no_numpy():
    mods = _modules_after("import sys, runpy\nsys.argv = ['tetracmm', '--help']\n"
                          "try:\n    runpy.run_module('scripts.cli', run_name='__main__')\n"
                          "except SystemExit:\n    pass")
    assert "numpy" not in mods
    assert not any(m.startswith("scripts.cmd_") for m in mods)


def test_cli_help_lines_are_those_the_modules_register():
    parser = build_parser()  # every module imported and registered
    sub = next(a for a in parser._actions if a.dest == "command")
    registered = {a.dest: a.help for a in sub._choices_actions}
    assert registered == {name: text for name, (_, text) in COMMANDS.items()}
    assert list(registered) == list(COMMANDS)


@pytest.mark.parametrize("argv, named", [
    (["fk", "--motors", "0", "0", "0"], "fk"),
    (["--config", "m.toml", "ik", "1", "2", "3"], "ik"),
    (["--conf", "m.toml", "budget"], "budget"),
    (["--config=m.toml", "bench", "--json"], "bench"),
    (["-h"], None),
])
def test_only_the_named_subcommand_is_registered_for_real(argv, named):
    parser = build_parser(argv)
    sub = next(a for a in parser._actions if a.dest == "command")
    real = {name for name, p in sub.choices.items() if p.add_help}
    expect = set() if named is None else {n for n, (m, _) in COMMANDS.items() if m == COMMANDS[named][0]}
    assert real == expect
    assert set(sub.choices) == set(COMMANDS)


def test_importing_kinematics_and_errors_loads_no_submodule_until_a_name_is_used():
    mods = _modules_after("import kinematics, errors")
    assert {m for m in mods if _top({m}) & {"kinematics", "errors"}} == {"kinematics", "kinematics._lazy", "errors"}
    used = _modules_after("import kinematics\nkinematics.inverse")
    assert "kinematics.mechanism" in used and "kinematics.workspace" not in used


@pytest.mark.parametrize("package", ["kinematics", "errors", "errors.calibration", "errors.metrology"])
def test_every_public_name_is_its_submodules_object(package):
    import importlib

    pkg = importlib.import_module(package)
    assert set(pkg.__all__) == set(pkg._lazy_exports)
    assert set(pkg.__all__) <= set(dir(pkg))
    for name in pkg.__all__:
        sub = importlib.import_module(f"{package}.{pkg._lazy_exports[name]}")
        assert getattr(pkg, name) is (sub if sub.__name__ == f"{package}.{name}" and not hasattr(sub, name)
                                      else getattr(sub, name)), name
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        getattr(pkg, "no_such_name")


def test_a_function_named_as_its_submodule_keeps_the_name_whichever_loads_first():
    # errors.jacobian is the function, even when the submodule errors/jacobian.py is imported first
    out = subprocess.run([sys.executable, "-c",
                          "import errors.jacobian, errors.significance, errors, kinematics\n"
                          "from errors import jacobian, significance\n"
                          "print(callable(errors.jacobian), callable(jacobian), callable(significance),"
                          " type(kinematics.jit).__name__)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True", "True", "module"]


def test_a_name_listed_twice_is_refused(monkeypatch):
    import types

    from kinematics import TetracmmError
    from kinematics._lazy import lazy_package

    probe = types.ModuleType("_lazy_probe")  # a throwaway package: the real ones stay as they are
    monkeypatch.setitem(sys.modules, "_lazy_probe", probe)
    with pytest.raises(TetracmmError, match="listed for both"):
        lazy_package("_lazy_probe", {"a": ("x",), "b": ("x",)})
    assert type(probe) is types.ModuleType  # refused before the package was made lazy
    lazy_package("_lazy_probe", {"a": ("x",), "b": ("y",)})
    assert probe._lazy_exports == {"x": "a", "y": "b"} and {"x", "y"} <= set(dir(probe))
