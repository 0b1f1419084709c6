"""Matplotlib figures (PNG) of the error model: Fig 12 (volumetric 3 sigma per point, AM vs MC)
and Fig 13 (AM versus MC sigma per axis). Plotting only: the numbers come from
:func:`errors.error_budget`."""

from __future__ import annotations

import numpy as np

from .figures import new_figure, save

__all__ = ["volumetric_figure", "am_vs_mc_figure"]


def _scale(values):
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return ("nm", 1e9) if v.size == 0 or np.median(v) < 10e-6 else ("µm", 1e6)


def _mark_failures(ax, budget, x):
    bad = ~budget.comparison.first_order_ok
    for xi in x[bad]:
        ax.axvspan(xi - 0.5, xi + 0.5, color="0.85", zorder=0, lw=0)


def volumetric_figure(budget, path, measured=None, measured_label="micro-CMM vs master CMM"):
    """Fig 12: volumetric 3 sigma = 3 sqrt(sx^2 + sy^2 + sz^2) at each point, AM solid and MC
    unfilled, and, given ``measured`` (n,) m, the hatched bars of the micro-CMM's error against
    the master CMM (from the virtual machine: ``tetracmm validate``). Points where first
    order fails are shaded and their bars clipped to the axis."""
    am, mc = budget.am.volumetric_3sigma, budget.mc.volumetric_3sigma
    ok = budget.comparison.first_order_ok
    unit, sc = _scale(am[ok] if np.any(ok) else am)
    x = np.asarray(budget.indices)
    fig, ax = new_figure(figsize=(12, 4.5))
    _mark_failures(ax, budget, x)
    top = 1.3 * np.nanmax(np.concatenate([am[ok], mc[ok]])) * sc if np.any(ok) else None
    e = None if measured is None else np.asarray(measured, float) * sc
    if top is not None and e is not None:
        top = max(top, 1.1 * np.nanmax(e))  # the axis first, then every bar clipped to it
    a = np.where(np.isfinite(am), am * sc, np.nan)
    m = np.where(np.isfinite(mc), mc * sc, np.nan)
    if top is not None:
        a, m = np.minimum(a, top), np.minimum(m, top)
    if e is None:
        ax.bar(x - 0.2, a, 0.4, color="tab:blue", label="AM (Eq 10)")
        ax.bar(x + 0.2, m, 0.4, facecolor="none", edgecolor="k", label=f"MC ({budget.mc.trials} trials)")
    else:
        ax.bar(x - 0.27, e, 0.27, facecolor="white", edgecolor="k", hatch="////", label=measured_label)
        ax.bar(x, a, 0.27, color="tab:blue", label="AM 3σ (Eq 10)")
        ax.bar(x + 0.27, m, 0.27, facecolor="none", edgecolor="k", label=f"MC 3σ ({budget.mc.trials} trials)")
    if top is not None:
        ax.set_ylim(0, top)
    ax.set_xticks(x)
    what = "AM vs MC" if measured is None else "micro-CMM vs AM vs MC"
    ax.set(xlabel="measuring point", ylabel=f"volumetric error, 3σ ({unit})",
           title=f"Fig 12: volumetric error, {what} — {budget.values} values, {budget.mode} mode"
           + (" (shaded: first order fails)" if np.any(~ok) else ""))
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def am_vs_mc_figure(budget, path):
    """Fig 13: sigma_x, sigma_y, sigma_z at each point, AM (lines) and MC (markers with 2 SE
    bars), and the MC/AM ratio with the 3 % band below."""
    am, mc, se = budget.am.sigma, budget.mc.sigma, budget.mc.sigma_se
    ok = budget.comparison.first_order_ok
    unit, sc = _scale(am[ok] if np.any(ok) else am)
    x = np.asarray(budget.indices)
    fig, (ax, axr) = new_figure(2, 1, figsize=(12, 7), sharex=True,
                                gridspec_kw={"height_ratios": [2.2, 1]})
    _mark_failures(ax, budget, x)
    _mark_failures(axr, budget, x)
    colors = ("tab:red", "tab:green", "tab:blue")
    for k, (name, col) in enumerate(zip("xyz", colors)):
        a = np.where(ok, am[:, k], np.nan) * sc
        ax.plot(x, a, "-", color=col, lw=1.5, label=f"AM σ{name}")
        ax.errorbar(x, np.where(ok, mc[:, k], np.nan) * sc, yerr=2 * np.where(ok, se[:, k], np.nan) * sc,
                    fmt="o", mfc="none", color=col, ms=5, capsize=2, label=f"MC σ{name}")
        axr.plot(x, budget.comparison.sigma_ratio[:, k], "o-", color=col, ms=3, lw=0.8)
    axr.axhspan(0.97, 1.03, color="tab:green", alpha=0.12, label="±3 %")
    axr.axhline(1.0, color="k", lw=0.6)
    lo = np.nanmin(budget.comparison.sigma_ratio[ok]) if np.any(ok) else 0.9
    hi = np.nanmax(budget.comparison.sigma_ratio[ok]) if np.any(ok) else 1.1
    axr.set_ylim(min(0.95, lo - 0.01), max(1.05, hi + 0.01))
    ax.set(ylabel=f"σ ({unit})", title=f"Fig 13: AM versus MC — {budget.values} values, {budget.mode} "
           f"mode" + (" (shaded: first order fails, not plotted)" if np.any(~ok) else ""))
    ax.legend(ncol=6, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.02), frameon=False)
    axr.set(xlabel="measuring point", ylabel="MC σ / AM σ")
    axr.set_xticks(x)
    axr.legend(fontsize=8, loc="lower right")
    return save(fig, path)
