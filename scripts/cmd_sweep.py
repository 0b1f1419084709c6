"""``tetracmm sweep``: the design study over machine-file parameters (sim.design)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .common import CLI_MODES, Progress, UsageError, add_executor_arguments, dump_json, make_executor

__all__ = ["register", "PARAMETER_NAMES", "OBJECTIVE_NAMES", "DEFAULT_RESOLUTION"]


# the names the help lists (kept light: registering a command imports nothing heavy; a test
# checks these against sim.design.PARAMETERS and OBJECTIVES)
PARAMETER_NAMES = ("theta_deg", "leg_length_m", "base_radius_m", "stroke_m", "es_m", "eb_m", "em_m", "ed_m",
                   "ecos_m", "eab_angle_arcsec", "eab_offset_m", "ep_m", "etheta_m")
OBJECTIVE_NAMES = ("max-cube", "max-volume", "min-error-with-cube", "min-max-error-with-cube")
DEFAULT_RESOLUTION = 0.010  # m, sim.design.SWEEP_RESOLUTION


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="design study: a grid over machine-file parameters, each design's workspace, AM error "
                      "and (optionally) an ensemble check; the best design for an objective",
        description="Parameters: " + ", ".join(PARAMETER_NAMES) + " (theta_deg and leg_length_m are independent; "
                    "base_radius_m sets the leg length at the design's theta), or any dotted machine-file key holding "
                    "one number. Objectives: min-error-with-cube (smallest mean AM volumetric 3 sigma where the "
                    "100 mm cube fits), min-max-error-with-cube, max-volume, max-cube (among admissible designs).")
    p.add_argument("--param", action="append", required=True, metavar="NAME=START:STOP:N",
                   help="a swept parameter: N values from START to STOP inclusive (repeat for a grid)")
    p.add_argument("--values", choices=("design", "actual"), default="design",
                   help="Table 1 column of the errors (and of the swept epsilons); default design")
    p.add_argument("--machines", type=int, default=0, metavar="M",
                   help="also an ensemble check of M >= 10 twins per admissible design (default 0: none)")
    p.add_argument("--seed", type=int, default=0, help="seed of every design's ensemble (default 0)")
    p.add_argument("--mode", choices=CLI_MODES, default="encoder",
                   help="measuring mode of the AM and the ensemble (default encoder; fused: at the Cramér-Rao bound)")
    p.add_argument("--objective", choices=OBJECTIVE_NAMES, default="min-error-with-cube",
                   help="what the best design is (default min-error-with-cube)")
    p.add_argument("--resolution", type=float, default=DEFAULT_RESOLUTION, metavar="M",
                   help=f"workspace grid of each design, m (default {DEFAULT_RESOLUTION}; validate uses 0.005)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for sweep.nc, sweep.json and the figures")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_executor_arguments(p)
    p.set_defaults(run=run)


def _base(args) -> dict:
    import tomllib

    from kinematics import ConfigError, default_machine_path, geometry_from_dict

    path = Path(args.config) if getattr(args, "config", None) else default_machine_path()
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(str(path), "machine file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"not valid TOML: {exc}") from None
    geometry_from_dict(data, source=str(path))  # the base machine itself must be valid
    return data


def run(args) -> int:
    import sim.design  # noqa: F401  (loaded before local workers are forked)
    from sim.design import apply_design, check_names, parse_range

    grid = dict(parse_range(text) for text in args.param)
    if len(grid) != len(args.param):
        raise UsageError(f"a parameter is swept twice: {[t.partition('=')[0] for t in args.param]}")
    if args.machines and args.machines < 10:
        raise UsageError(f"--machines must be 0 or >= 10 (an ensemble needs a spread), got {args.machines}")
    if args.machines < 0:
        raise UsageError(f"--machines must be >= 0, got {args.machines}")
    if not (math.isfinite(args.resolution) and 0.002 <= args.resolution <= 0.05):
        raise UsageError(f"--resolution must be within 0.002..0.05 m, got {args.resolution}")
    data = _base(args)
    check_names(list(grid), data)
    apply_design(data, {k: float(v[0]) for k, v in grid.items()}, args.values)  # the names apply to this file
    out = Path(args.out)
    with make_executor(args) as ex:  # before any work: an unreachable scheduler fails here
        out.mkdir(parents=True, exist_ok=True)
        return _sweep(args, data, grid, ex, out)


def _sweep(args, data, grid, ex, out) -> int:
    import time

    import numpy as np

    from sim.design import best_design, run_sweep, write_sweep

    from .figures_sweep import sweep_figures

    n = int(np.prod([len(v) for v in grid.values()]))
    bar = Progress(f"sweep ({n} designs)")
    t0 = time.perf_counter()
    ds = run_sweep(data, grid, values=args.values, machines=args.machines, seed=args.seed, mode=args.mode,
                   resolution=args.resolution, executor=ex if ex.workers > 1 else None, progress=bar)
    bar.close()
    wall = time.perf_counter() - t0
    best = best_design(ds, args.objective)
    ds.attrs.update({"objective": args.objective, "best_design": json.dumps(best), "wall_seconds": wall,
                     "executor": ex.describe()})
    write_sweep(ds, out / "sweep.nc")
    figures = [p.name for p in sweep_figures(ds, out, best)]
    adm = ds["admissible"].values == 1
    reasons = sorted({str(r) for r in ds["reason"].values.ravel() if r})
    summary = {"designs": n, "admissible": int(adm.sum()), "parameters": {k: v.tolist() for k, v in grid.items()},
               "values": args.values, "objective": args.objective, "best": best, "inadmissible_reasons": reasons,
               "wall_seconds": wall, "executor": ex.describe(), "files": ["sweep.nc", *figures]}
    (out / "sweep.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        dump_json(summary)
        return 0
    print(f"{n} designs ({int(adm.sum())} admissible) in {wall:.1f} s on {ex.describe()}; wrote {out / 'sweep.nc'}, "
          f"sweep.json and {len(figures)} figures")
    for r in reasons:
        print(f"  inadmissible: {r}")
    if best is None:
        print(f"no admissible design: no best design for {args.objective}")
        return 0
    vals = ", ".join(f"{k} = {v:g}" for k, v in best["values"].items())
    m = best["metrics"]
    print(f"best design ({args.objective}): {vals}: {best['metric']} {best['value']:.4g}; workspace "
          f"{m['workspace_volume_m3'] * 1e3:.2f} litres, largest cube {m['largest_cube_edge_m'] * 1e3:.0f} mm, "
          f"AM volumetric 3 sigma mean {m['am_vol3sigma_mean_m'] * 1e6:.3f} um / max "
          f"{m['am_vol3sigma_max_m'] * 1e6:.3f} um")
    return 0
