"""Perturbations: which error sources are injected into the virtual machine, and why.

A :class:`Perturbation` is a tuple of :class:`Injection` s, each one Table 1 source on one leg
(or the probe), split into

* a **systematic** part: fixed values, applied to a copied ``MjSpec`` by the source's
  function in :mod:`sim.edits` before compiling (a property of this machine, which a
  calibration could identify), and
* a **random** part: standard deviations of the same parameters, drawn afresh for every
  quasi-static measurement and applied to the compiled model for that measurement only
  (run-out, repeatability, sensor noise: what no calibration removes). For ``ed`` the
  random part is the laser noise; for ``em`` the repeatability of the lost motion.

A perturbation may also carry the machine's real guides, joints and lasers
(:attr:`Perturbation.components`, a :class:`sim.components.ComponentErrors`: seeded profiles that
change with the configuration, realised by the engine's per-configuration hook), drawn when
``sources`` names any of :data:`COMPONENT_SOURCES` (:data:`ALL_SOURCES`: all of them).

Build one from explicit values (:func:`inject`, :meth:`Perturbation.of`) or by a seeded
draw from Table 1 (:meth:`Perturbation.draw`, sigma from epsilon by
:meth:`kinematics.ErrorSources.standard_uncertainty`: epsilon / 3, Eq 13, or epsilon / sqrt(3)
for a uniform table).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import weakref
from typing import Mapping

import numpy as np

from kinematics import LEGS, Geometry, draw_errors, home_pose, laser_readings, readonly

from . import edits
from .components import COMPONENT_SOURCES, ComponentErrors
from .exceptions import SimError, SimInputError
from .seeding import independent_seeds

__all__ = ["SOURCES", "COMPONENT_SOURCES", "ALL_SOURCES", "PARAMETERS", "DEFAULT_RANDOM_SHARE", "Injection",
           "Perturbation", "inject"]

SOURCES = ("es", "eb", "em", "ed", "ecos", "eab", "etheta", "ep", "motor_path")
#: Table 1's sources (and the motor paths), then the real guides, joints and lasers
ALL_SOURCES = SOURCES + COMPONENT_SOURCES
_COMPONENT_KEY = 0x67756964  # the components' seed stream of a draw
# parameters of each source's edit function and their shapes
PARAMETERS = {
    "es": {"offset": (3,)},
    "eb": {"offset": (2,)},
    "em": {"gap": ()},
    "ed": {"bias": ()},
    "ecos": {"tilt": (2,)},
    "eab": {"offset": (), "angle": ()},
    "etheta": {"rotation": (2,)},
    "ep": {"offset": (3,)},
    "motor_path": {"position": (3,), "tilt": (2,)},
}
# share of each source's variance that a Table 1 draw puts into the random part
DEFAULT_RANDOM_SHARE = {"es": 0.0, "eb": 0.0, "em": 0.5, "ed": 0.5, "ecos": 0.0, "eab": 0.0,
                        "etheta": 0.0, "ep": 0.0, "motor_path": 0.0}


def _um(a) -> str:
    a = np.atleast_1d(np.asarray(a, float)) * 1e6
    return "(" + ", ".join(f"{v:.4g}" for v in a) + ") um" if a.size > 1 else f"{a[0]:.4g} um"


def _urad(a) -> str:
    a = np.atleast_1d(np.asarray(a, float)) * 1e6
    return "(" + ", ".join(f"{v:.4g}" for v in a) + ") urad" if a.size > 1 else f"{a[0]:.4g} urad"


def _why(source, leg, s, r) -> str:
    """What an injection changes physically and which measuring-model parameter it hits."""
    rnd = {k: v for k, v in r.items() if np.any(v != 0)}
    tail = ("; random part sigma " + ", ".join(f"{k} {_um(v) if k not in ('tilt', 'rotation', 'angle') else _urad(v)}"
                                              for k, v in rnd.items())) if rnd else ""
    text = {
        "es": lambda: f"spherical joint {leg}: centre offset {_um(s['offset'])} from the motor path "
                      f"(site pivot_{leg}); the measuring model puts p_{leg} on the nominal path: "
                      f"x_{leg}, y_{leg}, z_{leg} error",
        "eb": lambda: f"runner {leg}: bore misses the pivot by {_um(s['offset'])} across the leg "
                      f"(site runner_pivot_{leg}); the leg axis is off the pivot, so the angle between the "
                      f"lines pivot-tip changes (first order in paper mode, Eq 6) while |p_{leg} - tip| "
                      f"changes only by offset^2 / 2 l (second order in encoder mode)",
        "em": lambda: f"motor {leg}: backlash gap {_um(s['gap'])} (joint backlash_{leg}); the carriage "
                      f"lags the encoder by half the gap, sign by approach direction: z_{leg} error",
        "ed": lambda: f"laser {leg}: bias {_um(s['bias'])} (site laser_origin_{leg} moved along the "
                      f"beam): l_{leg} error",
        "ecos": lambda: f"laser {leg}: beam tilted {_urad(s['tilt'])} from the leg (site "
                        f"laser_origin_{leg}); the reading is r/cos(phi): l_{leg} cosine error",
        "eab": lambda: f"laser {leg}: beam offset {_um(s['offset'])} and reflector tilted "
                       f"{_urad(s['angle'])} (site laser_origin_{leg}, geom reflector_{leg}); the reading "
                       f"is long by offset*tan(angle) = {float(s['offset']) * math.tan(float(s['angle'])) * 1e9:.4g} nm: "
                       f"l_{leg} Abbe error",
        "etheta": lambda: f"leg {leg}: rotated {_urad(s['rotation'])} about the apex (body leg_{leg}); "
                          f"the angles between legs (beta, Eq 6) change: paper-mode error; the encoder mode "
                          f"does not use the angles (the lasers still measure |p_{leg} - tip|)",
        "ep": lambda: f"probe: ball centre offset {_um(s['offset'])} from the apex (site tip); the "
                      f"model measures the apex: tip error",
        "motor_path": lambda: f"motor {leg} path: home moved {_um(s['position'])}, axis tilted "
                              f"{_urad(s['tilt'])} (body carriage_{leg}, joint motor_{leg}); the pivot "
                              f"leaves the nominal path: x_{leg}, y_{leg}, z_{leg} error",
    }[source]()
    return text + tail


def _param(source, name, value) -> np.ndarray:
    shape = PARAMETERS[source][name]
    a = np.asarray(value, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise SimInputError(f"{source}.{name} must have shape {shape} and be finite, got {value!r}")
    return readonly(a)


@dataclasses.dataclass(frozen=True, eq=False)
class Injection:
    """One error source injected on one leg (``leg`` None for the probe ``ep``).

    Attributes
    ----------
    source : one of :data:`SOURCES`
    leg : "a" | "b" | "c" | None
    systematic : {parameter: array}   values of the edit (SI: m, rad), see :data:`PARAMETERS`
    random : {parameter: array}       standard deviations of the per-measurement part (SI)
    why : str                          the physical change and the parameter it affects (property)
    """

    source: str
    leg: str | None
    systematic: Mapping[str, np.ndarray]
    random: Mapping[str, np.ndarray]

    @functools.cached_property
    def why(self) -> str:
        """The physical change and the parameter it affects (text made on first use)."""
        return _why(self.source, self.leg, self.systematic, self.random)

    @functools.cached_property
    def has_random(self) -> bool:
        return any(np.any(v != 0) for v in self.random.values())

    def to_dict(self) -> dict:
        return {"source": self.source, "leg": self.leg,
                "systematic": {k: v.tolist() for k, v in self.systematic.items()},
                "random_sigma": {k: v.tolist() for k, v in self.random.items()},
                "why": self.why}


def inject(source: str, leg: str | None = None, *, random: Mapping | None = None, **values) -> Injection:
    """An :class:`Injection` of explicit values: ``inject("es", "a", offset=[1e-6, 0, 0])``.

    Parameters not given are zero; ``random`` gives standard deviations of the random part
    by parameter name (e.g. ``inject("ed", "b", bias=1e-6, random={"bias": 5e-8})``).
    """
    if source not in SOURCES:
        raise SimInputError(f"unknown error source {source!r}; expected one of {SOURCES}")
    per_leg = edits.EDITS[source][1]
    if per_leg and leg not in LEGS:
        raise SimInputError(f"source {source!r} needs a leg in {LEGS}, got {leg!r}")
    if not per_leg and leg is not None:
        raise SimInputError(f"source {source!r} has no leg, got {leg!r}")
    params = PARAMETERS[source]
    for k in list(values) + list(random or {}):
        if k not in params:
            raise SimInputError(f"{source} has no parameter {k!r}; expected {sorted(params)}")
    s = {k: _param(source, k, values.get(k, np.zeros(shape))) for k, shape in params.items()}
    r = {k: _param(source, k, (random or {}).get(k, np.zeros(shape))) for k, shape in params.items()}
    if any(np.any(v < 0) for v in r.values()):
        raise SimInputError(f"random standard deviations must be >= 0, got {dict(random or {})}")
    if source == "em" and s["gap"] < 0:
        raise SimInputError(f"a backlash gap must be >= 0, got {float(s['gap'])}")
    return Injection(source, leg, s, r)


_ZEROS = {shape: readonly(np.zeros(shape)) for shape in {sh for ps in PARAMETERS.values() for sh in ps.values()}}


def _drawn(source: str, leg: str | None, *, random: Mapping | None = None, **values) -> Injection:
    """:func:`inject` for the values of a draw (finite, of the right shapes, sigmas >= 0 by
    construction), without the checks. ``random``: {parameter: sigma}, one float for every
    component of the parameter (``np.full(shape, sigma)``); ``has_random`` is set from them."""
    params = PARAMETERS[source]
    random = random or {}
    s = {k: (readonly(values[k]) if k in values else _ZEROS[shape]) for k, shape in params.items()}
    r = {k: (readonly(np.full(shape, random[k])) if k in random else _ZEROS[shape]) for k, shape in params.items()}
    inj = Injection(source, leg, s, r)
    inj.__dict__["has_random"] = any(float(v) != 0.0 for v in random.values())  # the cached property's value
    return inj


_HOME: "weakref.WeakKeyDictionary[Geometry, np.ndarray]" = weakref.WeakKeyDictionary()


def _home_readings(geometry: Geometry) -> np.ndarray:
    """The home laser readings (3,) m of ``geometry`` (cached)."""
    r = _HOME.get(geometry)
    if r is None:
        r = _HOME[geometry] = laser_readings(geometry, home_pose(geometry).lengths)
    return r


@dataclasses.dataclass(frozen=True, eq=False)
class Perturbation:
    """The error sources injected into a virtual machine, and where they came from.

    Attributes
    ----------
    injections : tuple of :class:`Injection`
    origin : "none" | "explicit" | "design" | "actual"
    seed : int or None     seed of the draw (tables only)
    random_share : {source: float}   variance share given to the random parts (draws only)
    distribution : "normal" | "uniform"   of the random parts' draws (a table's distribution;
        explicit injections: normal)
    components : ComponentErrors or None   the real guides, joints and lasers (systematic: one
        draw per machine, evaluated at each configuration)
    """

    injections: tuple = ()
    origin: str = "none"
    seed: int | None = None
    random_share: Mapping[str, float] = dataclasses.field(default_factory=dict)
    distribution: str = "normal"
    components: ComponentErrors | None = None

    # ---- construction ----------------------------------------------------------------------
    @classmethod
    def none(cls) -> "Perturbation":
        return cls()

    @classmethod
    def of(cls, *injections: Injection) -> "Perturbation":
        """Explicit injections (see :func:`inject`)."""
        for i in injections:
            if not isinstance(i, Injection):
                raise SimInputError(f"expected Injection, got {type(i).__name__} {i!r:.60}")
        return cls(tuple(injections), origin="explicit" if injections else "none")

    def with_components(self, components: ComponentErrors | None) -> "Perturbation":
        """A copy carrying ``components`` (the real guides, joints and lasers; None: none)."""
        if components is not None and not isinstance(components, ComponentErrors):
            raise SimInputError(f"expected ComponentErrors, got {type(components).__name__}")
        origin = "explicit" if (self.origin == "none" and components is not None) else self.origin
        return dataclasses.replace(self, components=components, origin=origin)

    @classmethod
    def draw(cls, geometry: Geometry, values: str = "design", seed: int = 0, *,
             random_share: Mapping[str, float] | None = None, sources=SOURCES,
             motor_path_sigma: tuple = (0.0, 0.0)) -> "Perturbation":
        """A seeded draw of every source from Table 1 column ``values`` (sigma by the table's
        :meth:`~kinematics.ErrorSources.standard_uncertainty`: epsilon/3, or epsilon/sqrt(3) for a
        table marked uniform, whose systematic parts are then uniform).

        For each source, a share ``f`` (:data:`DEFAULT_RANDOM_SHARE`, override per source
        with ``random_share``) of the variance goes into the random part
        (sigma_random = sigma sqrt(f)), the rest into the drawn systematic value
        (sigma_systematic = sigma sqrt(1 - f)). Per source:

        * es: pivot offset, 3 components; eb: bore offset, 2 components across the leg;
          ep: probe offset, 3 components.
        * em: gap = 2 |N(0, sigma)| (so half the gap, the carriage's lag, has rms sigma; at a fixed
          approach side the lag has mean 0.80 sigma and spread 0.60 sigma across machines, where
          the AM's z_i takes a zero-mean N(0, sigma^2): negligible beside ed in both tables).
        * ed: bias N(0, sigma); its random part is the laser noise.
        * ecos (common to the three lasers): tilt phi with r_home (1/cos phi - 1) = |N(0, sigma)|.
        * eab (common): offset = eab_offset along the runner x, reflector angle N(0, eab_angle/3),
          so offset tan(angle) has sigma eab/3.
        * etheta: leg rotation, 2 components, sigma = etheta / (3 l_home) rad.
        * motor_path (not in Table 1): ``motor_path_sigma`` = (position m, tilt rad) sigmas.
        * the components (:data:`COMPONENT_SOURCES`, not in Table 1): the machine file's guides,
          joints and lasers, :meth:`sim.components.ComponentErrors.draw` from the stream
          ``independent_seeds(seed, 1, key)`` (the Table 1 draws do not change when they are added).

        The draw is a function of (``values``, ``seed``, ``random_share``, ``sources``) alone.
        """
        unknown = [s for s in sources if s not in ALL_SOURCES]
        if unknown:
            raise SimInputError(f"unknown error source {unknown[0]!r}; expected one of {ALL_SOURCES}")
        parts = tuple(s for s in sources if s in COMPONENT_SOURCES)
        sources = tuple(s for s in sources if s in SOURCES)
        comp = (ComponentErrors.draw(geometry, independent_seeds(seed, 1, _COMPONENT_KEY)[0], parts)
                if parts else None)
        t = geometry.error_table(values)
        share = dict(DEFAULT_RANDOM_SHARE)
        for k, v in (random_share or {}).items():
            if k not in SOURCES or not 0.0 <= float(v) <= 1.0:
                raise SimInputError(f"random_share needs sources in {SOURCES} and shares in [0, 1], got {k!r}: {v!r}")
            share[k] = float(v)
        rng = np.random.default_rng(seed)
        l_home = geometry.home_leg_length
        r_home = _home_readings(geometry)
        sd = t.standard_uncertainty  # the one epsilon -> sigma rule (as errors.InputModel)

        def draw(sigma, shape=()):  # a systematic value of standard deviation sigma, the table's distribution
            return draw_errors(rng, sigma, t.distribution, size=shape)

        out = []
        ecos_mag = abs(draw(sd(t.ecos)))
        ecos_dir = rng.uniform(0, 2 * math.pi)
        eab_angle = draw(sd(t.eab_angle))
        for leg_i, leg in enumerate(LEGS):
            for src in sources:
                if src == "ep":
                    continue
                f = share[src]
                ss, sr = math.sqrt(1 - f), math.sqrt(f)
                if src == "es":
                    sig = sd(t.es)
                    out.append(_drawn("es", leg, offset=draw(sig * ss, 3), random={"offset": sig * sr}))
                elif src == "eb":
                    sig = sd(t.eb)
                    out.append(_drawn("eb", leg, offset=draw(sig * ss, 2), random={"offset": sig * sr}))
                elif src == "em":
                    sig = sd(t.em)
                    out.append(_drawn("em", leg, gap=2 * abs(draw(sig * ss)), random={"gap": sig * sr}))
                elif src == "ed":
                    sig = sd(t.ed)
                    out.append(_drawn("ed", leg, bias=draw(sig * ss), random={"bias": sig * sr}))
                elif src == "ecos":
                    phi = math.acos(r_home[leg_i] / (r_home[leg_i] + ecos_mag * ss))
                    out.append(_drawn("ecos", leg, tilt=phi * np.array([math.cos(ecos_dir), math.sin(ecos_dir)])))
                elif src == "eab":
                    out.append(_drawn("eab", leg, offset=t.eab_offset, angle=eab_angle * ss,
                                      random={"angle": sd(t.eab_angle) * sr}))
                elif src == "etheta":
                    sig = sd(t.etheta) / l_home
                    out.append(_drawn("etheta", leg, rotation=draw(sig * ss, 2),
                                      random={"rotation": sig * sr}))
                elif src == "motor_path":
                    sp, st = motor_path_sigma
                    out.append(_drawn("motor_path", leg, position=draw(sp * ss, 3), tilt=draw(st * ss, 2),
                                      random={"position": sp * sr, "tilt": st * sr}))
                else:
                    raise SimInputError(f"unknown error source {src!r}; expected one of {SOURCES}")
        if "ep" in sources:
            f = share["ep"]
            sig = sd(t.ep)
            out.append(_drawn("ep", None, offset=draw(sig * math.sqrt(1 - f), 3),
                              random={"offset": sig * math.sqrt(f)}))
        return cls(tuple(out), origin=values, seed=int(seed),
                   random_share={k: share[k] for k in sources}, distribution=t.distribution, components=comp)

    def __add__(self, other: "Perturbation") -> "Perturbation":
        origin = self.origin if other.origin == "none" else other.origin if self.origin == "none" else "combined"
        if self.injections and other.injections and self.distribution != other.distribution:
            raise SimError(f"cannot add perturbations whose random parts are {self.distribution} and "
                             f"{other.distribution}")
        if self.components is not None and other.components is not None:
            raise SimError("cannot add two perturbations that both carry components (guides, joints, lasers)")
        return Perturbation(self.injections + other.injections, origin=origin,
                            seed=self.seed if self.seed is not None else other.seed,
                            random_share={**self.random_share, **other.random_share},
                            distribution=self.distribution if self.injections else other.distribution,
                            components=self.components if self.components is not None else other.components)

    # ---- use ---------------------------------------------------------------------------------
    @property
    def has_random(self) -> bool:
        return any(i.has_random for i in self.injections)

    def apply(self, spec):
        """A copy of ``spec`` (``mujoco.MjSpec``) with the systematic parts applied; the random
        parts' standard deviations are recorded where MuJoCo has a field for them (the laser
        sensors' ``noise``), and a backlash joint is added wherever ``em`` is injected."""
        out = spec.copy()
        for inj in self.injections:
            fn = edits.EDITS[inj.source][0]
            args = (inj.leg,) if inj.leg is not None else ()
            if inj.source == "ed":
                fn(out, *args, bias=float(inj.systematic["bias"]), noise=float(inj.random["bias"]))
            else:
                fn(out, *args, **{k: (float(v) if v.ndim == 0 else v) for k, v in inj.systematic.items()})
        return out

    def random_edits(self, rng: np.random.Generator):
        """One draw of the random parts: a list of ``(injection, {parameter: value})``, each value of
        its standard deviation from :attr:`distribution` (:func:`kinematics.draw_errors`)."""
        out = []
        for inj in self.injections:
            if inj.has_random:
                out.append((inj, {k: draw_errors(rng, v, self.distribution, size=v.shape)
                                  for k, v in inj.random.items()}))
        return out

    def to_dict(self) -> dict:
        """The record of what was injected: origin, seed, shares, and every injection with its why."""
        out = {"origin": self.origin, "seed": self.seed, "random_share": dict(self.random_share),
               "distribution": self.distribution, "injections": [i.to_dict() for i in self.injections]}
        if self.components is not None:
            out["components"] = self.components.to_dict()
        return out

    def describe(self) -> str:
        """One line per injection."""
        lines = [i.why for i in self.injections]
        if self.components is not None:
            lines.append(self.components.describe())
        return "\n".join(lines) if lines else "no injected errors (nominal machine)"
