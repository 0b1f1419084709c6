"""``tetracmm budget``: the error budget at the measuring points (paper §5.1, Figs 12-13).

All numerics are in :func:`errors.error_budget`; this module prints them (nm or µm on the
terminal, SI in ``--json``) and writes the Fig 12 and Fig 13 PNGs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import CLI_MODES, Progress, UsageError, add_sources_argument, dump_json, load, seed
from .outputs import Outputs

__all__ = ["register", "run", "FIGURE_NAMES"]

FIGURE_NAMES = ("fig12_volumetric.png", "fig13_am_vs_mc.png")  # the files --png DIR writes


def register(sub) -> None:
    p = sub.add_parser("budget", help="error budget: AM vs MC at the measuring points (Figs 12-13)")
    p.add_argument("--values", choices=("design", "actual"), default="design",
                   help="Table 1 column (default design)")
    p.add_argument("--mode", choices=CLI_MODES, default="encoder",
                   help="measuring model (default encoder)")
    p.add_argument("--reference", choices=("a", "b", "c"), default="b",
                   help="paper mode's stationary motor (default b, as in Fig 4)")
    p.add_argument("--points", type=int, default=30, metavar="N",
                   help="the first N of the 30 measuring points (default 30)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mc", type=int, default=10_000, metavar="M",
                   help="fixed Monte Carlo trials (default 10000, as the paper)")
    g.add_argument("--adaptive", action="store_true",
                   help="adaptive Monte Carlo of GUM S1 §7.9 (blocks of 10^4, n_dig = 2)")
    p.add_argument("--max-trials", type=int, default=1_000_000, metavar="M",
                   help="adaptive mode: stop after this many trials (default 10^6)")
    p.add_argument("--probe", action="store_true",
                   help="add the probe error ep of Table 1 as an extra tip term (the paper leaves it out)")
    add_sources_argument(p, "the input model's sources: table (Table 1's, as the paper; default) or all (and the "
                        "thermal terms: temperature offset and gradient; the real guides' straightness and "
                        "pitch/yaw, the joints' run-out and the lasers' linearity; the leg tubes' modulus and wall, "
                        "what the frame's compensation does not know: the machine file's [thermal], "
                        "[guides], [joints], [lasers.linearity], [frame.legs])")
    p.add_argument("--seed", type=seed, default=0, help="Monte Carlo seed (default 0)")
    p.add_argument("--json", action="store_true", help="JSON in SI units")
    p.add_argument("--png", metavar="DIR", help=f"write {' and '.join(FIGURE_NAMES)} into DIR (created if missing)")
    p.set_defaults(run=run)


def _unit(values):
    """('nm', 1e9) or ('um', 1e6) for a set of lengths in m."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return ("nm", 1e9) if v.size == 0 or np.median(np.abs(v)) < 10e-6 else ("um", 1e6)


def _f(x, scale, width=8, digits=1):
    x = float(x)
    if not np.isfinite(x):
        return f"{'inf' if x > 0 else 'nan':>{width}s}"
    v = x * scale
    return f"{v:{width}.{digits}f}" if abs(v) < 10 ** (width - digits - 2) else f"{v:{width}.2e}"


def run(args) -> int:
    if args.mc < 2:
        raise UsageError(f"--mc must be >= 2 trials, got {args.mc}")
    if args.max_trials != 1_000_000 and not args.adaptive:
        raise UsageError("--max-trials applies to --adaptive only")
    if args.adaptive and args.max_trials < 20_000:
        raise UsageError(f"--max-trials must be >= 20000 (two blocks of 10^4), got {args.max_trials}")
    from errors import error_budget

    g = load(args)
    with Outputs() as outputs:
        png_dir = outputs.directory(args.png, "--png") if args.png else None
        progress = Progress("adaptive MC") if args.adaptive else None
        b = error_budget(g, values=args.values, mode=args.mode, reference=args.reference,
                         points=args.points, trials=10_000 if args.adaptive else args.mc,
                         adaptive=args.adaptive, seed=args.seed, max_trials=args.max_trials,
                         probe=args.probe, progress=progress, sources=args.sources)
        if progress is not None:
            progress.close()
        if png_dir is not None:
            from .figures_errors import am_vs_mc_figure, volumetric_figure

            volumetric_figure(b, png_dir / FIGURE_NAMES[0])
            am_vs_mc_figure(b, png_dir / FIGURE_NAMES[1])
    figs = [Path(args.png) / name for name in FIGURE_NAMES] if args.png else []
    if args.json:
        d = b.to_dict()
        d["figures"] = [str(f) for f in figs]
        dump_json(d)
        return 0
    _print(b)
    for f in figs:
        print(f"figure  {f}")
    return 0


def _gain_warning(b) -> str | None:
    from kinematics import PAPER_GAIN_LIMIT

    hi = b.high_gain
    if not np.any(hi):
        return None
    pts = ", ".join(str(int(i)) for i in np.asarray(b.indices)[hi])
    return (f"warning: {b.mode}-mode gain above {PAPER_GAIN_LIMIT:g} at points {pts} (up to "
            f"{np.max(b.gain[hi]):.3g}): a 1 nm length error can move the estimate by more than "
            f"{PAPER_GAIN_LIMIT:g} nm there")


def _print(b) -> None:
    am, mc, c = b.am, b.mc, b.comparison
    kind = (f"adaptive (GUM S1 7.9), {mc.blocks} blocks, "
            f"{'converged' if mc.converged else 'NOT converged'}") if b.mc.blocks > 1 else "fixed"
    print(f"error budget: {b.values} values (Table 1)"
          + (f", with the sources beyond it ({', '.join(b.inputs.extra_sources)})" if b.inputs.extra_sources else "")
          + f", {b.mode} mode"
          + (f" (reference {b.reference})" if b.mode == "paper" else "")
          + f", {len(b.indices)} measuring points, MC {mc.trials} trials {kind}, seed {b.seed}")
    print("\ninputs (epsilon = 3 sigma, Eq 13; " + b.inputs.distribution + ")")
    from errors import PARAMETER_GROUPS, PARAMETER_NAMES, PARAMETER_UNITS

    table = set(PARAMETER_GROUPS["paper"]) | set(PARAMETER_GROUPS["bore"]) | set(PARAMETER_GROUPS["rotation"])
    for k, name in enumerate(PARAMETER_NAMES):
        e, s = b.inputs.epsilon[k], b.inputs.sigma[k]
        if name not in table and e == 0:  # a later group's parameter at epsilon 0 (--sources table): not listed
            continue
        if PARAMETER_UNITS[k] != "m":
            unit = "(relative)" if PARAMETER_UNITS[k] == "1" else PARAMETER_UNITS[k]
            print(f"  {name:7s} eps {e:10.3e} {unit}   sigma {s:10.3e} {unit}")
        else:
            u, sc = _unit([e])
            print(f"  {name:7s} eps {_f(e, sc, 10, 3)} {u}   sigma {_f(s, sc, 10, 3)} {u}")
    u, sc = _unit(am.sigma[np.isfinite(am.sigma)])
    print(f"\n{'pt':>3s} {'tip (mm)':>26s} | {'AM sigma x y z (' + u + ')':>26s} | "
          f"{'MC sigma x y z (' + u + ')':>26s} | {'AM 3s vol':>9s} {'MC 3s vol':>9s} | "
          f"{'MC/AM':>5s} {'in AM ell':>9s} {'GUM S1 8':>13s} first order")
    for k, idx in enumerate(b.indices):
        tip = " ".join(f"{v * 1e3:8.2f}" for v in b.state.tip[k])
        a = " ".join(_f(v, sc) for v in am.sigma[k])
        m = " ".join(_f(v, sc) for v in mc.sigma[k])
        r = c.sigma_ratio[k]
        worst = r[np.argmax(np.abs(r - 1))] if np.all(np.isfinite(r)) else float("nan")
        fo = "ok" if c.first_order_ok[k] else "FAILS"
        print(f"{idx:3d} {tip} | {a} | {m} | {_f(am.volumetric_3sigma[k], sc, 9)} "
              f"{_f(mc.volumetric_3sigma[k], sc, 9)} | {worst:5.3f} {c.coverage[k]:9.4f} "
              f"{str(c.s1_status[k]):>13s} {fo}")
    warning = _gain_warning(b)
    if warning:
        print(warning)
    if b.crb is not None:
        ratio = (am.volumetric_3sigma / b.crb.volumetric_3sigma)[c.first_order_ok]  # where the AM holds
        print(f"\nCramer-Rao bound (all six readings, the same inputs): volumetric 3 sigma "
              f"{_f(b.crb.volumetric_3sigma.min(), sc).strip()} .. {_f(b.crb.volumetric_3sigma.max(), sc).strip()} {u}; "
              + (f"this mode's AM / bound {ratio.min():.3f} .. {ratio.max():.3f} where its first order holds"
                 if ratio.size else "this mode's first order fails at every point"))
    ok = c.first_order_ok
    if np.any(ok):
        r = c.sigma_ratio[ok]
        print(f"\nwhere first order holds ({ok.sum()} points): MC/AM sigma {r.min():.4f} .. {r.max():.4f}; "
              f"AM 95 % ellipsoid (k = {am.k:.3f}) holds {c.coverage[ok].min():.4f} .. "
              f"{c.coverage[ok].max():.4f} of the MC trials (expected band "
              f"{c.coverage_band[0]:.4f} .. {c.coverage_band[1]:.4f}, {c.coverage_in_band[ok].sum()} "
              f"points in it); MC ellipsoid k_p {np.nanmin(mc.coverage_factor[ok]):.3f} .. "
              f"{np.nanmax(mc.coverage_factor[ok]):.3f}")
    if np.any(~ok):
        print(f"first order FAILS at {int((~ok).sum())} points:")
        for k in np.flatnonzero(~ok):
            print(f"  point {b.indices[k]:2d}: " + "; ".join(c.reasons[k]))
    print("GUM S1 §8 validation (n_dig = 2): " + ", ".join(
        f"{s} {int(np.sum(c.s1_status == s))}" for s in ("validated", "inconclusive", "not validated"))
        + ("" if mc.blocks > 1 else "  (a fixed 10^4 run is too noisy to decide at n_dig = 2: use --adaptive)"))
    sig = b.significance
    print("\nshare of the variance over the points where the AM holds (x / y / z / volumetric):")
    share = sig.workspace_share("source")
    width = max(7, *(len(n) for n in sig.sources))
    for s_i in np.argsort(-share[3]):
        print(f"  {sig.sources[s_i]:{width}s} " + " ".join(f"{100 * v:6.2f} %" for v in share[:, s_i]))
    top = sig.ranking(by="parameter")[:5]
    print("  top parameters (volumetric): " + ", ".join(f"{n} {100 * v:.1f} %" for n, v in top))
    if b.tightening:
        t = b.tightening[0]
        print(f"\ntighten first: {t.source}. Halving it takes the mean volumetric 3 sigma from "
              f"{t.mean_before * sc:.1f} to {t.mean_after * sc:.1f} {u} ({-100 * t.reduction:.1f} %), "
              f"the worst point from {t.max_before * sc:.1f} to {t.max_after * sc:.1f} {u}.")
        rest = ", ".join(f"{x.source} {-100 * x.reduction:.1f} %" for x in b.tightening[1:])
        if rest:
            print(f"  halving any other instead: {rest}")
    pc = b.paper_claim
    pf = b.probing_force
    if pf is not None:
        print(f"probing force ({1e3 * pf['force_N']:g} mN) in the elastic terms (their columns under it, computed): "
              f"alone <= {pf['force_alone_max']:.2e} of the volumetric variance (the weight's: "
              f"{pf['weight'][-1]:.2e}); with the weight it changes their share by <= {pf['change_max']:.1e} of itself")
    print("\npaper's design-value claim sigma = (70, 60, 50) nm; this model with the design values:")
    for mode in ("encoder", "paper"):
        d = pc[mode]
        if not d.get("points_used"):
            continue
        s = np.asarray(d["model_sigma_mean_m"]) * 1e9
        es = np.asarray(d["es_for_paper_sigma_m"]) * 1e9
        print(f"  {mode:7s} mean sigma ({s[0]:.0f}, {s[1]:.0f}, {s[2]:.0f}) nm over {d['points_used']} points, "
              f"es {100 * d['es_share']:.2f} % of the variance; the claim needs es = "
              f"({es[0]:.0f}, {es[1]:.0f}, {es[2]:.0f}) nm instead of {pc['es_design_m'] * 1e9:.0f} nm")
