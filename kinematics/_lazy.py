"""Lazy public names of a package (the pattern of the Scientific Python SPEC 1, as in scipy and
scikit-image): ``import kinematics`` loads no submodule; a public name imports the submodule
that defines it at its first use (``kinematics.inverse`` loads :mod:`kinematics.mechanism` and
what it needs, nothing else). Start-up is then what a command uses, not the whole package.

A public name that is also its submodule's name (``errors.jacobian`` the function, defined in
``errors/jacobian.py``) stays the public name: the import system's binding of the submodule on
its package is refused for it (the eager ``from .jacobian import jacobian`` did the same by
rebinding), so ``errors.jacobian`` is the function whichever module was imported first.
"""

from __future__ import annotations

import sys
import types
from importlib import import_module  # bound here: a test's patched importlib.import_module does not reach it

__all__ = ["lazy_package"]


class _LazyPackage(types.ModuleType):
    """A package module whose public names (``_lazy_exports``: name -> submodule) load on first use."""

    def __getattr__(self, name):
        exports = self.__dict__.get("_lazy_exports", {})
        if name not in exports:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        module = import_module(f"{self.__name__}.{exports[name]}")
        value = module if exports[name] == name and not hasattr(module, name) else getattr(module, name)
        types.ModuleType.__setattr__(self, name, value)  # later lookups are plain attribute reads
        return value

    def __setattr__(self, name, value):
        exports = self.__dict__.get("_lazy_exports", {})
        if (isinstance(value, types.ModuleType) and exports.get(name) == name
                and value.__name__ == f"{self.__name__}.{name}" and hasattr(value, name)):
            return  # the submodule errors.jacobian bound as errors.jacobian: the function keeps the name
        types.ModuleType.__setattr__(self, name, value)

    def __dir__(self):
        return sorted(set(self.__dict__) | set(self.__dict__.get("_lazy_exports", {})))


def lazy_package(name: str, submodules: dict) -> None:
    """Make the package ``name`` (call from its ``__init__`` with ``__name__``) lazy: ``submodules``
    maps each submodule (relative name) to the public names it defines; a submodule listed among
    its own names (``"jit": ("jit",)``) is itself public."""
    exports = {}
    for sub, names in submodules.items():
        for n in names:
            if n in exports:
                from .exceptions import TetracmmError

                raise TetracmmError(f"{name}: public name {n!r} listed for both {exports[n]!r} and {sub!r}")
            exports[n] = sub
    module = sys.modules[name]
    module._lazy_exports = exports
    module.__class__ = _LazyPackage
