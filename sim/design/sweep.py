"""The design study (``tetracmm sweep``): a grid of designs, each judged by its workspace and errors.

Per design (:func:`evaluate_design`, one task):

* the workspace (``kinematics.compute_workspace`` at ``resolution``, 10 mm by default, its
  100 mm cube checked on the faces at ``check_pitch``, 5 mm): volume, largest cube edge,
  whether the paper's 100 mm cube fits;
* where it fits, the design cube: the 100 mm cube the workspace places nearest the home tip.
  On a 5 x 5 x 5 grid in it: the AM's volumetric 3 sigma (Eq 10, the ``--values`` column of
  Table 1, in ``mode``, one of :data:`kinematics.MODES`: encoder unless asked), its mean and max,
  and the largest paper-mode gain;
* with ``machines`` M >= 10, an ensemble check (``sim.validation.ensemble_check``) of M
  virtual machines at the 30 measuring points moved to the design cube's centre: passed, and
  the largest and median s / sigma_AM. Every design draws its machines from the same seed
  (common random numbers: designs differ by their physics, not by their draws).

A design whose machine file is invalid, which has no workspace, or in which the 100 mm cube
does not fit is *inadmissible*: ``admissible`` is 0, ``reason`` says why, and the cube's
figures are NaN. :func:`run_sweep` evaluates the grid on an executor and returns an
``xarray.Dataset`` (one dimension per parameter, its values as the coordinate), written to
netCDF by :func:`write_sweep` (h5netcdf engine). :func:`best_design` picks the design an
objective (:data:`OBJECTIVES`) prefers.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from errors import InputModel, NominalState, analytic_model
from kinematics import TetracmmError, compute_workspace, home_pose, inverse, measure, measuring_points, reachable

from .. import SimInputError, chunks
from ..validation import ensemble_check
from .parameters import design_geometry

__all__ = ["evaluate_design", "run_sweep", "write_sweep", "read_sweep", "best_design", "cube_grid", "OBJECTIVES", "METRICS",
           "SWEEP_RESOLUTION", "SWEEP_CHECK_PITCH", "CUBE_EDGE", "GRID_PER_AXIS"]

SWEEP_RESOLUTION = 0.010  # m, workspace grid of a design (validate uses 5 mm)
SWEEP_CHECK_PITCH = 0.005  # m, the 100 mm cube's faces
CUBE_EDGE = 0.100  # m, the paper's design cube
GRID_PER_AXIS = 5  # AM grid in the cube
SWEEP_MC_TRIALS = 2000  # the ensemble check's Monte Carlo (reported beside the AM, not judged)

# name -> (unit, description); every design has each (NaN where it does not apply)
METRICS = {
    "admissible": ("1", "1 where the machine file is valid, a workspace exists and the 100 mm cube fits"),
    "workspace_volume_m3": ("m^3", "reachable volume (voxels of the grid)"),
    "largest_cube_edge_m": ("m", "largest axis-aligned cube in the workspace (grid, conservative)"),
    "cube_100mm_fits": ("1", "1 if the 100 mm cube fits (faces checked finely)"),
    "am_vol3sigma_mean_m": ("m", "AM volumetric 3 sigma, mean over the 5x5x5 grid in the design cube"),
    "am_vol3sigma_max_m": ("m", "AM volumetric 3 sigma, max over the grid"),
    "paper_gain_max": ("1", "largest paper-mode gain over the grid"),
    "ensemble_passed": ("1", "1 / 0: the ensemble check of M twins passed / failed (NaN: not run)"),
    "ensemble_ratio_max": ("1", "largest s / sigma_AM of the ensemble over points and axes"),
    "ensemble_ratio_median": ("1", "median s / sigma_AM of the ensemble"),
}

OBJECTIVES = {
    "min-error-with-cube": ("am_vol3sigma_mean_m", min,
                            "smallest mean AM volumetric 3 sigma among the designs where the 100 mm cube fits"),
    "min-max-error-with-cube": ("am_vol3sigma_max_m", min,
                                "smallest largest AM volumetric 3 sigma among the designs where the cube fits"),
    "max-volume": ("workspace_volume_m3", max, "largest workspace among the admissible designs"),
    "max-cube": ("largest_cube_edge_m", max, "largest cube among the admissible designs"),
}


def _nan_metrics() -> dict:
    return {k: math.nan for k in METRICS}


def cube_grid(center, edge: float = CUBE_EDGE, n: int = GRID_PER_AXIS) -> np.ndarray:
    """An n x n x n grid (n^3, 3) m spanning the cube of ``edge`` about ``center``."""
    g = np.linspace(-edge / 2, edge / 2, n)
    return np.asarray(center, float) + np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def evaluate_design(design: dict, data: dict, values: str, *, machines: int = 0, seed: int = 0,
                    mode: str = "encoder", resolution: float = SWEEP_RESOLUTION,
                    check_pitch: float = SWEEP_CHECK_PITCH) -> dict:
    """The metrics of one design (:data:`METRICS`, plus ``reason``): see the module docstring.

    ``design`` {parameter: value} written into the parsed machine file ``data``
    (:func:`~.parameters.apply_design`); ``values`` the Table 1 column of the errors.
    """
    out = _nan_metrics()
    out["admissible"], out["reason"] = 0.0, ""
    try:
        g = design_geometry(data, design, values)
    except TetracmmError as exc:
        out["reason"] = f"invalid machine file: {str(exc).splitlines()[0]}"
        return out
    try:
        home_ok, _, rejected = reachable(g, home_pose(g).tip[None])
    except TetracmmError as exc:
        out["reason"] = f"no workspace: {str(exc).splitlines()[0]}"
        return out
    if not home_ok[0]:  # the workspace grows from the home tip: none without it
        out["reason"] = "no workspace: the home configuration breaks " + ", ".join(
            k.replace("_", " ") for k, v in rejected.items() if v[0])
        out["workspace_volume_m3"], out["largest_cube_edge_m"], out["cube_100mm_fits"] = 0.0, 0.0, 0.0
        return out
    try:
        ws = compute_workspace(g, resolution=resolution, cube_edge=CUBE_EDGE, check_pitch=check_pitch)
    except TetracmmError as exc:
        out["reason"] = f"no workspace: {str(exc).splitlines()[0]}"
        return out
    out["workspace_volume_m3"] = ws.volume
    out["largest_cube_edge_m"] = ws.largest_cube_edge
    out["cube_100mm_fits"] = float(ws.cube_100mm_fits)
    if not ws.cube_100mm_fits:
        out["reason"] = (f"the 100 mm cube does not fit (largest cube {ws.largest_cube_edge * 1e3:.0f} mm "
                         f"at a {resolution * 1e3:g} mm grid)")
        return out
    center = ws.cube_100mm_center
    grid = cube_grid(center)
    motors, ok = inverse(g, grid, strict=False)
    if not np.all(ok):
        out["reason"] = "a point of the design cube's grid has no configuration"
        return out
    state = NominalState.from_tips(g, grid, motors=motors)
    am = analytic_model(state, InputModel.from_table(g, values), mode=mode)
    out["am_vol3sigma_mean_m"] = float(np.mean(am.volumetric_3sigma))
    out["am_vol3sigma_max_m"] = float(np.max(am.volumetric_3sigma))
    out["paper_gain_max"] = float(np.max(measure(g, motors, state.lengths, mode="paper", strict=False).gain))
    if machines:
        points = measuring_points(g) - measuring_points(g).mean(axis=0) + center
        try:
            e = ensemble_check(g, points, values=values, machines=machines, seed=seed, mode=mode,
                               mc_trials=SWEEP_MC_TRIALS)
        except TetracmmError as exc:  # e.g. a twin whose laser misses its reflector
            out["reason"] = f"the ensemble check failed to run: {str(exc).splitlines()[0]}"
            return out
        out["ensemble_passed"] = float(e.passed)
        out["ensemble_ratio_max"] = float(np.max(e.ratio_sim_over_am))
        out["ensemble_ratio_median"] = float(np.median(e.ratio_sim_over_am))
    out["admissible"] = 1.0
    return out


def _designs_task(designs, data, values, options) -> list:
    return [evaluate_design(d, data, values, **options) for d in designs]


def run_sweep(data: dict, grid: dict, *, values: str = "design", machines: int = 0, seed: int = 0,
              mode: str = "encoder", resolution: float = SWEEP_RESOLUTION, check_pitch: float = SWEEP_CHECK_PITCH,
              executor=None, progress=None):
    """Evaluate every design of ``grid`` ({parameter: values (k,)}, the outer product) on
    ``executor`` (here if None). Returns an ``xarray.Dataset``: dimensions the parameters in
    order, variables :data:`METRICS` and ``reason``, attributes the settings."""
    import xarray as xr

    names = list(grid)
    axes = [np.asarray(grid[k], float) for k in names]
    designs = [dict(zip(names, map(float, combo))) for combo in itertools.product(*axes)]
    options = {"machines": machines, "seed": seed, "mode": mode, "resolution": resolution,
               "check_pitch": check_pitch}
    tasks = chunks(designs, 1)
    if executor is None:
        parts = []
        for k, t in enumerate(tasks):
            parts.append(_designs_task(t, data, values, options))
            if progress is not None:
                progress(k + 1, len(tasks))
    else:
        parts = executor.map(_designs_task, tasks, data, values, options, progress=progress)
    rows = [r for p in parts for r in p]
    shape = tuple(len(a) for a in axes)
    coords = {k: (k, a, {"units": _unit(k)}) for k, a in zip(names, axes)}
    variables = {k: (names, np.array([r[k] for r in rows], float).reshape(shape),
                     {"units": METRICS[k][0], "description": METRICS[k][1]}) for k in METRICS}
    variables["reason"] = (names, np.array([r["reason"] for r in rows], dtype=object).reshape(shape),
                           {"description": "why a design is inadmissible (empty if admissible)"})
    attrs = {"values": values, "mode": mode, "machines": int(machines), "seed": int(seed),
             "workspace_resolution_m": float(resolution), "cube_check_pitch_m": float(check_pitch),
             "cube_edge_m": CUBE_EDGE, "am_grid_per_axis": GRID_PER_AXIS,
             "ensemble_mc_trials": SWEEP_MC_TRIALS if machines else 0,
             "base_machine": str(data.get("machine", {}).get("name", ""))}
    return xr.Dataset(variables, coords=coords, attrs=attrs)


def _unit(name: str) -> str:
    from .parameters import PARAMETERS

    if name in PARAMETERS:
        return PARAMETERS[name].unit
    tail = name.rsplit("_", 1)[-1]
    return tail if tail in ("m", "deg", "rad", "arcsec", "kg") else ""


def best_design(ds, objective: str = "min-error-with-cube") -> dict | None:
    """The design ``objective`` (:data:`OBJECTIVES`) prefers among the admissible ones (ties
    within 1e-9 relative: the larger workspace for an error objective, the smaller mean error
    for a size objective):
    ``{"values": {parameter: value}, "metric": name, "value": float, "index": tuple}``, or
    None if no design is admissible."""
    if objective not in OBJECTIVES:
        raise SimInputError(f"unknown objective {objective!r}; expected one of {sorted(OBJECTIVES)}")
    metric, pick, _ = OBJECTIVES[objective]
    v = np.where(ds["admissible"].values == 1, ds[metric].values, np.nan)
    if not np.any(np.isfinite(v)):
        return None
    best = np.nanmin(v) if pick is min else np.nanmax(v)
    # designs within 1e-9 of the best (e.g. an AM that does not depend on a swept length) tie:
    # the larger workspace wins a tie on the error, the smaller mean error a tie on the size
    tie = np.isfinite(v) & (np.abs(v - best) <= 1e-9 * abs(best))
    other = ds["workspace_volume_m3"].values if metric.startswith("am_") else -ds["am_vol3sigma_mean_m"].values
    flat = int(np.nanargmax(np.where(tie, other, np.nan)))
    index = np.unravel_index(flat, v.shape)
    dims = list(ds["admissible"].dims)
    return {"values": {d: float(ds[d].values[i]) for d, i in zip(dims, index)}, "metric": metric,
            "value": float(v[index]), "index": tuple(int(i) for i in index), "objective": objective,
            "metrics": {k: float(ds[k].values[index]) for k in METRICS}}


def write_sweep(ds, path) -> None:
    """``ds`` to netCDF-4 (h5netcdf engine; strings variable-length)."""
    ds.to_netcdf(path, engine="h5netcdf", invalid_netcdf=False)


def read_sweep(path):
    """The Dataset of :func:`write_sweep` (loaded into memory, the file closed)."""
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()
