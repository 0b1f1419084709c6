"""The validation report (``DIR/report.md``): every figure of ``tetracmm validate``, pass/fail
per check, the settings and seed. Formatting only: the numbers come from :mod:`sim.validation`."""

from __future__ import annotations

import numpy as np

__all__ = ["render_report", "headline_table"]

_UNITS = {"m": 1.0, "mm": 1e3, "um": 1e6, "nm": 1e9}


def _f(x, unit="nm", digits=3):
    """``x`` metres in ``unit``; below a hundredth of the unit, in metres with an exponent."""
    v = x * _UNITS[unit]
    if v != 0 and abs(v) < 0.01:
        return f"{x:.2e} m"
    return f"{v:.{digits}g} {unit}"


#: the E_n coverage's states as the report names them
_STATE_NAMES = {"nominal": "uncalibrated", "calibrated": "calibrated"}


def _mark(ok):
    return "pass" if ok else "**FAIL**"


def headline_table(v) -> str:
    """The report's headline: one row per check."""
    n = v.nominal
    rows = [
        "| check | figure | limit | result |", "|---|---|---|---|",
        f"| nominal agreement, quasi-static ({n.configurations} configurations) | "
        + ", ".join(f"{m} {_f(x)}" for m, x in n.quasi_static_max.items())
        + f" | {_f(n.limit)} | {_mark(n.quasi_static_passed)} |",
        f"| nominal agreement, dynamic ({n.dynamic_trajectory}, {n.dynamic_speed * 1e3:g} mm/s) | "
        + ", ".join(f"{m} {_f(x)}" for m, x in n.dynamic_max.items())
        + f" (constraint residual {_f(n.dynamic_residual_max)}) | first-order effect of the residual, "
        + ", ".join(f"{m} {_f(x)}" for m, x in n.dynamic_bound.items()) + f" | {_mark(n.dynamic_passed)} |",
    ]
    c = v.columns
    worst = {m: max((val for p, val in c.worst[m].items() if not c.zero_column[m][p]), default=0.0) for m in c.worst}
    zero = max((val for m in c.worst for p, val in c.worst[m].items()
                if c.zero_column[m][p] and p not in c.second_order.get(m, {})), default=0.0)
    second = c.second_order.get("encoder", {})
    bore = (f"; bore offsets in encoder mode zero to first order, \\|e\\| ≤ {max(second.values()):.4f} × the "
            f"second-order bound \\|∂tip/∂l\\| δ²/2l (≤ {_f(max(c.second_order_bound['encoder'].values()))})"
            if second else "")
    rows.append(f"| Jacobian column by column ({len(c.notes)} parameters x {len(c.points_used['encoder'])} points, "
                f"δ = {_f(c.delta, 'um')}) | worst relative difference: "
                + ", ".join(f"{m} {w:.2e}" for m, w in worst.items()) + f"; zero columns max {_f(zero)}{bore} | 2 %; 1e-12 m; the bound | {_mark(c.passed)} |")
    for e in v.ensembles:
        lo_e, hi_e = e.model.ratio_range
        beside = "".join(f"; {label}: {a.ratio_range[0]:.3f} .. {a.ratio_range[1]:.3f}"
                         for label, a in e.variants.items())
        judged = "" if e.model.judged is None else f", {int(e.model.judged.sum())} points where its first order holds"
        every = "" if e.sources == "table" else ", all sources"
        rows.append(f"| ensemble, {e.values} values{every}, {e.mode} mode ({e.machines} machines{judged}) | σ_sim/σ_AM "
                    f"{lo_e:.3f} .. {hi_e:.3f}{beside} | every simultaneous {100 * e.confidence:g} % interval contains 1 | "
                    f"{_mark(e.passed)} |")
    for e in getattr(v, "elastic_ensembles", ()):
        lo_e, hi_e = e.model.ratio_range
        judged = "" if e.model.judged is None else f", {int(e.model.judged.sum())} points where its first order holds"
        rows.append(f"| ensemble, {e.values} values, all sources, elastic-thermal twin, {e.mode} mode ({e.machines} "
                    f"machines{judged}: the elastic frame under gravity, its tubes drawn, estimates compensated) | "
                    f"σ_sim/σ_AM {lo_e:.3f} .. {hi_e:.3f} | every simultaneous {100 * e.confidence:g} % interval "
                    f"contains 1 | {_mark(e.passed)} |")
    for p in v.points30_modes or (v.points30,):
        lo, hi = p.chi2_interval
        rows.append(f"| 30-point experiment ({p.values} values, {p.mode} mode) | χ² of micro-CMM − master {p.chi2:.1f} "
                    f"({p.chi2_dof} dof, normalised {p.chi2 / p.chi2_dof:.3f}); \\|micro − master\\| ≤ "
                    f"{_f(float(np.nanmax(p.error_vs_master)), 'um')}, AM 3σ {_f(float(np.nanmin(p.am_3sigma)), 'um')} .. "
                    f"{_f(float(np.nanmax(p.am_3sigma)), 'um')}, {len(p.outside)} outside | χ² in its central "
                    f"{100 * p.confidence:g} % interval {lo:.1f} .. {hi:.1f} | {_mark(p.passed)} |")
    rows += _elastic_rows(v.elastic)
    t = v.thermal
    size = [np.linalg.norm(e, axis=-1) for e in t.twin_error.values()]
    rows.append(f"| thermal terms vs the twin's expansion ({len(t.cases)} fields x {len(size[0])} points) | worst "
                f"relative difference \\|e − J θ\\| / \\|J θ\\| {max(t.worst.values()):.2e} (second order: "
                f"{min(t.order.values()):.2f} .. {max(t.order.values()):.2f}); \\|e\\| up to "
                f"{_f(max(float(e.max()) for e in size), 'um')} | {t.tolerance:g} | {_mark(t.passed)} |")
    en = getattr(v, "en_coverage", None)
    if en is not None:
        c0 = en.checks[0]
        states = sorted({c.state for c in en.checks})
        rows.append(f"| E_n coverage, {en.settings['values']} values ({c0.machines} machines, "
                    f"{', '.join(_STATE_NAMES.get(s, s) for s in states)}) | fraction with \\|E_n\\| ≤ 1: "
                    + ", ".join(f"{c.task} {c.fraction_within:.2f}" for c in en.checks)
                    + " | in the 99 % interval of the count each U claims ("
                    + ", ".join(f"{c.task} {c.interval99[0]:.2f} .. {c.interval99[1]:.2f} about {c.claimed.mean():.4f}"
                                for c in en.checks) + ")"
                    f" | {_mark(en.passed)} |")
    for name, f in v.findings.items():
        lo_r, hi_r = f["ratio_sim_over_am_range"]
        mlo, mhi = f["model_ratio_sim_over_am_range"]
        rows.append(f"| finding: {name} | σ_sim/σ_AM {lo_r:.3f} .. {hi_r:.3f} (the project's mapping: "
                    f"{mlo:.3f} .. {mhi:.3f}) | the same rule | {f['verdict']} (not a check of the project's model) |")
    return "\n".join(rows)


def _elastic_rows(e) -> list:
    """The elastic frame's three checks as headline rows (none without them)."""
    if e is None:
        return []
    d = e.to_dict()
    comp = d["compensation"]["modes"]
    worst = max(comp, key=lambda m: comp[m]["compensated_over_deflection_max"])
    return [
        f"| elastic frame: twin vs closed-form compliance ({e.points} points, bearings rigid) | max relative "
        f"difference {e.compliance_difference.max():.2e} | {100 * e.compliance_limit:g} % | {_mark(e.compliance_passed)} |",
        f"| elastic frame: static equilibrium (every solve) | loops {_f(e.loop_residual_max)}, remaining step "
        f"{e.step_max:.2e}, forces {e.force_residual_max:.1e} N | {e.equilibrium_limit:g} m | "
        f"{_mark(e.equilibrium_passed)} |",
        f"| elastic frame: sag and probing-force compensation ({e.points + e.configurations} configurations, 4 modes) | "
        f"compensated error / the tip's deflection (the uncompensated sag) ≤ "
        f"{comp[worst]['compensated_over_deflection_max']:.2e} ({worst}) | "
        f"{100 * e.compensation_limit:g} % | {_mark(e.compensation_passed)} |",
    ] + ([] if e.columns is None else [
        f"| elastic frame: the elastic terms' columns (twins with E 1 % low, wall 10 µm thinner; 3 compensated modes) | "
        f"worst relative difference {max(v for m, w in e.columns.worst.items() if m != 'encoder' for v in w.values()):.2e} "
        f"(encoder: ≤ {max(e.columns.worst.get('encoder', {0: 0.0}).values()):.2f} × its second-order bound) | "
        f"{100 * e.columns.limit:g} % | {_mark(e.columns.passed)} |"])


def _elastic_section(e) -> list:
    if e is None:
        return []
    d = e.to_dict()
    sag = d["gravity_sag"]
    out = ["## 5. The elastic frame", "",
           "The checks above (1-4) run on the rigid frame, the legs welded to the hub: they judge the paper's "
           "geometric model, which leaves the frame's deflection out. On the elastic twin (the legs on hinges at "
           "their roots, stiffness 3EI/L following the runner, the tubes' weight through a Maxwell-Betti spring "
           "reference) the gravity sag reaches the paper mode's estimate at first order and the encoder mode's "
           f"at second order (measured below: {_f(_comp_max(d, 'encoder'))} uncompensated), so the nominal agreement "
           "of 1e-9 m could not hold there without a compensation the geometric model does not have.", "",
           f"Gravity sag of the twin (bearings rigid) at the {e.points} points: |sag| {_f(sag['twin_norm_range_m'][0], 'um')}"
           f" .. {_f(sag['twin_norm_range_m'][1], 'um')}; against the closed form of the tripod "
           f"{sag['twin_vs_closed_form_max_rel']:.1e} relative (second order: the twin's deformed geometry). "
           f"Tip compliance, twin (1 N central differences about the loaded state) vs closed form: "
           f"{e.compliance_difference.max():.1e} at most. The static equilibria: {e.iterations_max} chord iterations "
           f"at most, {1e3 * e.seconds_per_configuration:.3g} ms per configuration against "
           f"{1e6 * e.mj_forward_seconds:.3g} µs for one mj_forward of the same model.", "",
           f"The compensation (errors.compensation: the closed form's chord deflections turned into the frame's "
           f"angle changes for the angle modes) on the physical machine (bearings as the machine file says) under "
           f"gravity and the probing force ({1e3 * e.probing_force:g} mN, seeded directions), at the "
           f"{e.points} points and {e.configurations} random configurations; the frame's deflection at the tip there "
           f"{_f(d['compensation']['deflection_range_m'][0], 'um')} .. {_f(d['compensation']['deflection_range_m'][1], 'um')}. "
           "The check: the compensated error ≤ 1 % of the uncompensated sag, the tip's deflection itself, at "
           "every configuration and in every mode (the paper mode's gain amplifies the compensation's remainder: "
           "its fixed point is iterated to convergence).", "",
           "| mode | uncompensated max | compensated max | compensated / deflection | compensated / uncompensated error | "
           "configurations |", "|---|---|---|---|---|---|"]
    for m, r in d["compensation"]["modes"].items():
        out.append(f"| {m} | {_f(r['uncompensated_max_m'], 'um')} | {_f(r['compensated_max_m'], 'um')} | "
                   f"{r['compensated_over_deflection_max']:.2e} | {r['compensated_over_uncompensated_error_max']:.2e} | "
                   f"{r['points_used']} |")
    out += ["", "The paper mode only where its gain at the configuration is below 100; the FE comparison of the "
            "closed form (≤ 2 %) is a test (tests/test_sim_elastic.py, PyNite).", ""]
    c = e.columns
    if c is not None:
        out += ["The elastic terms (errors.elastic: what the compensation gets wrong when the tubes' modulus or wall "
                "differ from the machine file's): twins with E 1 % low (dE_rel = +0.01) and the wall 10 µm thinner "
                "(dwall = +10 µm), under gravity, compensated with the nominal model; the change of each mode's "
                "error e against J δ. Compensated modes: worst |e − Jδ| / |Jδ| ≤ 3 %; encoder mode (a zero column): "
                "|e| against its second-order bound 1.1 ((1 + r)² − 1) |e₀| + 1e-12 m.", "",
                "| mode | dE_rel: max \\|J δ\\| | worst | dwall: max \\|J δ\\| | worst |", "|---|---|---|---|---|"]
        for m, w in c.worst.items():
            out.append(f"| {m} | {_f(c.column_max[m]['dE_rel'], 'um')} | {w['dE_rel']:.2e} | "
                       f"{_f(c.column_max[m]['dwall'], 'um')} | {w['dwall']:.2e} |")
        out.append("")
    return out


def _comp_max(d, mode):
    return d["compensation"]["modes"].get(mode, {}).get("uncompensated_max_m", float("nan"))


def _comparison(v) -> list:
    """The modes side by side (issue 13): the twin's and the AM's sigma per mode and Table 1
    column, with the Cramer-Rao bound of the six readings beside them."""
    rows = v.comparison
    if not rows:
        return []
    out = ["### The measuring modes compared", "",
           "Mean over the points judged (the paper mode: where its first order holds) of σ x, y, z and of the "
           "volumetric 3σ = 3 √(σx² + σy² + σz²): σ_sim the scatter of the twin's machines, AM the analytic model, "
           "CRB the Cramér–Rao bound of the tip from all six readings under the same input model (no unbiased "
           "estimator from these readings does better; the fused mode reaches it).", "",
           "| values | mode | points | σ_sim x y z | AM σ x y z | CRB σ x y z | 3σ vol sim (max) | AM | CRB |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        xyz = lambda a: " ".join(_f(x, "um") for x in a)  # noqa: E731
        crb = r.get("crb_sigma_m")
        out.append(f"| {r['values']} | {r['mode']} | {r['points']} | {xyz(r['sim_sigma_m'])} | {xyz(r['am_sigma_m'])} | "
                   f"{xyz(crb) if crb else '—'} | {_f(r['sim_volumetric_3sigma_m'], 'um')} "
                   f"({_f(r['sim_volumetric_3sigma_max_m'], 'um')}) | {_f(r['am_volumetric_3sigma_m'], 'um')} | "
                   f"{_f(r['crb_volumetric_3sigma_m'], 'um') if crb else '—'} |")
    return out + [""]


def _agreement_text(a, name) -> str:
    """What one model's ensemble comparison shows (its verdict and, if it fails, the diagnosis)."""
    if a.contains_one:
        return f"Every simultaneous interval contains 1 for {name}: its σ is what the physics gives."
    text = f"**The intervals do not all contain 1 for {name}: it fails.** "
    if a.diagnosis:
        text += (f"Diagnosis (information only): leaving {a.diagnosis} out of this AM brings every interval to "
                 f"contain 1 (σ_sim/σ_AM without it {a.diagnosis_ratio.min():.3f}..{a.diagnosis_ratio.max():.3f}); "
                 f"with it the AM's σ is {100 * a.am_change:.1f} % too large on average.")
        if a.diagnosis == "eb" and a.mapping == "paper":
            text += (" The paper's mapping puts runner-block parallelism eb onto the pivot coordinates x_i, y_i; in the "
                     "physics a bore offset moves the leg axis off the pivot, and the encoder-mode lasers measure "
                     "|p_i − tip| to second order (|o|²/2l, 1.9 nm at 40 µm), so eb hardly reaches the tip.")
    else:
        text += "No single Table 1 source left out explains it."
    return text


def render_report(v, figures: dict, run: dict | None = None) -> str:
    """Markdown text of the report; ``figures`` maps a title to a PNG file name beside it;
    ``run`` (``run_id``, ``started``, ``command``) names the run that wrote it."""
    s = v.settings
    out = [
        "# tetracmm validation report", "",
    ]
    if run:
        out += [f"Run `{run['run_id']}`, started {run['started']}: `{run['command']}`. The SHA-256 of every "
                "file of this run is in `validation.json` (`run.files`).", ""]
    out += [
        f"**{'PASSED' if v.passed else 'FAILED'}**: " + ", ".join(
            f"{name} {'passed' if ok else 'FAILED'}" for name, ok in v.checks.items()) + ".", "",
        f"Settings: machines {s['machines']}, seed {s['seed']}, {s['points']} measuring points, "
        f"{s['configurations']} quasi-static configurations, MC {s['mc_trials']} trials, measuring mode "
        f"{s['mode']}, column δ {s['column_delta_m'] * 1e6:g} µm, machine `{s['geometry']}`"
        + ("" if s.get("sources", "table") == "table" else ", ensembles with all sources (Table 1's, thermal, "
           "guides, joints, lasers)") + ". "
        f"Wall time {v.wall_seconds:.1f} s.", "",
        "## Headline", "", headline_table(v), "",
    ]
    n = v.nominal
    out += ["## 1. Nominal agreement", "",
            "The unperturbed virtual machine's sensors through the measuring model against its true tip "
            "(site `tip`), quasi-static (projected onto the constraint manifold) and along a dynamic run "
            "driven through the actuators.", "",
            "| | " + " | ".join(f"{m} mode" for m in n.quasi_static_max) + " |",
            "|---|" + "---|" * len(n.quasi_static_max),
            "| quasi-static max error | " + " | ".join(_f(x) for x in n.quasi_static_max.values()) + " |",
            "| dynamic max error | " + " | ".join(_f(x) for x in n.dynamic_max.values()) + " |",
            "| dynamic allowed (first-order effect of the residual) | "
            + " | ".join(_f(x) for x in n.dynamic_bound.values()) + " |", "",
            f"Quasi-static constraint residual max {_f(n.quasi_static_residual_max)}; dynamic "
            f"{_f(n.dynamic_residual_max)}. The paper mode is judged where its gain is below 100 "
            "(nearer level pivots it amplifies rounding without bound).", ""]
    c = v.columns
    out += ["## 2. The Jacobian column by column", "",
            f"Each parameter injected alone into the physics (δ = {c.delta * 1e6:g} µm or its angle; the thermal "
            "terms as a temperature field of 1 K or 1 K/m), at every point: the simulated estimation error e against J[:, k] δ, δ being the input error the physics "
            "realised (model input minus the simulator's truth). Relative difference |e − Jδ| / |Jδ| "
            "(zero columns: |e|). Paper mode at points " + ", ".join(map(str, c.points_used.get("paper", [])))
            + " (the others have a paper-mode gain ≥ 100).", "",
            "| parameter | injected | " + " | ".join(c.worst) + " |", "|---|---|" + "---|" * len(c.worst)]
    for name, note in c.notes.items():
        cells = []
        for mode in c.worst:
            if mode not in c.worst:
                cells.append("—")
                continue
            val = c.worst[mode][name]
            ok = c.passed_by_parameter[mode][name]
            if name in c.second_order.get(mode, {}):
                text = (f"zero to first order, \\|e\\| {_f(val)} = {c.second_order[mode][name]:.4f} × the "
                        f"second-order bound")
            else:
                text = f"zero column, \\|e\\| {_f(val)}" if c.zero_column[mode][name] else f"{val:.2e}"
            cells.append(text + ("" if ok else " **FAIL**"))
        out.append(f"| {name} | {note} | " + " | ".join(cells) + " |")
    gaps = c.assumption_gap.get("encoder", {})
    if gaps:
        out += ["", "The analytic model treats the cosine and Abbé errors as one common length error. Against the "
                "physics with the injected size: "
                + "; ".join(f"{k} differs by up to {100 * g:.2g} %" for k, g in gaps.items())
                + " (a cosine error scales with each laser's reading, so it is not common; the Abbé error "
                "offset × tan(angle) is).", ""]
    if c.second_order.get("encoder"):
        out += ["The runner-bore offsets (eb1_i, eb2_i: leg i's axis off its pivot by δ across the leg, in the "
                "leg's frame). The laser measures along the axis, so the line pivot–tip is √(l² + |o|²) long: "
                "in encoder mode the estimate's sphere radius is short by |o|²/(l + √(l² + |o|²)) ≤ |o|²/2l, and "
                "|e| ≤ |∂tip/∂l_i| |o|²/2l_i (the bound; the check allows it 2 % for rounding). In paper mode "
                "the offset turns the line off the leg and changes Eq (6)'s angle to first order, "
                "δγ_rj = −(v_r·o_j/l_j + v_j·o_r/l_r)/sin β, a first-order column judged as the others.", ""]
    out += ["## 3. Ensembles of virtual machines", ""]
    for e in v.ensembles:
        r = e.ratio_sim_over_am
        every = "" if e.sources == "table" else (
            " Every machine also holds its guides' straightness and pitch/yaw, its joints' run-out and its lasers' "
            "linearity (seeded profiles) and stands in a temperature field drawn from the thermal epsilons; the AM "
            "holds the same sources (`InputModel.from_table(..., sources=\"all\")`).")
        out += [f"### {e.values} values, {e.mode} mode: {e.machines} machines, seed {e.seed}"
                + ("" if e.sources == "table" else ", all sources"), "",
                f"Spread of the simulated estimation error across the machines (σ_sim) over the AM σ and the "
                f"MC σ, per point and axis; intervals from χ²({e.machines - 1}); the check: every simultaneous "
                f"{100 * e.confidence:g} % interval (Bonferroni over the {r.size} intervals) contains 1. The AM under "
                f"test is the project's (Table 1 mapped as the physics realises it: eb as the runner-bore offsets)."
                + every, "",
                f"σ_sim/σ_AM: x {r[:, 0].min():.3f}..{r[:, 0].max():.3f}, y {r[:, 1].min():.3f}..{r[:, 1].max():.3f}, "
                f"z {r[:, 2].min():.3f}..{r[:, 2].max():.3f}; σ_sim/σ_MC {e.ratio_sim_over_mc.min():.3f}.."
                f"{e.ratio_sim_over_mc.max():.3f}.", ""]
        out.append(_agreement_text(e.model, "the project's model"))
        for label, a in e.variants.items():
            out += ["", f"Finding (not a check of the project's model): **{label}**, judged by the same rule on the "
                        f"same machines: σ_sim/σ_AM {a.ratio_range[0]:.3f}..{a.ratio_range[1]:.3f}. "
                    + _agreement_text(a, label)]
        out += ["", "| point | σ_sim/σ_AM x y z | 99 % interval x | y | z |", "|---|---|---|---|---|"]
        for i in range(len(r)):
            ci = e.ci[i]
            out.append(f"| {i + 1} | {r[i, 0]:.3f} {r[i, 1]:.3f} {r[i, 2]:.3f} | "
                       + " | ".join(f"{lo:.3f}..{hi:.3f}" for lo, hi in ci) + " |")
        out.append("")
    out += _comparison(v)
    p = v.points30
    lo, hi = p.chi2_interval
    out += ["## 4. The 30-point experiment (Fig 12)", "",
            f"One virtual machine with {p.values} errors (every Table 1 source, probe included; systematic and random "
            "parts) measures the points; the virtual master CMM (5 µm volumetric) measures the true tips.", "",
            "The check. The differences micro-CMM − master at the points are correlated (one machine: its systematic "
            "errors are shared by every point). Under the analytic model their joint covariance is "
            "C[k, m] = J_k A_sys J_m^T (+ the probe offset, turning with the frame) + δ_km (J_k A_rand J_k^T + the "
            "master CMM's noise), A_sys and A_rand the input covariance split by the machine's random shares; "
            f"χ² = dᵀ C⁻¹ d is then χ²({p.chi2_dof}). Measured: χ² = {p.chi2:.1f} (normalised "
            f"{p.chi2 / p.chi2_dof:.3f}), central {100 * p.confidence:g} % interval {lo:.1f} .. {hi:.1f}: "
            f"{'inside, pass' if p.passed else '**outside, FAIL**'}. Per point against the AM volumetric 3σ "
            "(the paper's Fig 12, information):", "",
            "| point | micro-CMM − master | micro-CMM − truth | AM 3σ | MC 3σ | inside |", "|---|---|---|---|---|---|"]
    for i in range(len(p.tips)):
        out.append(f"| {i + 1} | {_f(p.error_vs_master[i], 'um')} | {_f(p.error_vs_truth[i], 'um')} | "
                   f"{_f(p.am_3sigma[i], 'um')} | {_f(p.mc_3sigma[i], 'um')} | "
                   f"{'yes' if p.error_vs_master[i] <= p.am_3sigma[i] else '**no**'} |")
    out += ["", ("Points outside the budget: " + ", ".join(map(str, p.outside)) + ".") if p.outside
            else "Every point is inside the AM 3σ budget.", ""]
    out += _elastic_section(v.elastic)
    t = v.thermal
    out += ["## 6. The thermal terms against the twin's expansion", "",
            "The twin at a temperature field (every part of the measuring chain expanded by α L ΔT at its "
            "temperature: base, guides, hub, leg tubes, laser mounts) measures the points, one after the other; its "
            "estimation error e against the error model's first order J[:, thermal] θ(t), θ = (ΔT + drift t, "
            "∂T/∂x, ∂T/∂y, ∂T/∂z). The neglected term is second order (relative size ~ α ΔT ~ 1e-5 per K): the "
            f"limit is {t.tolerance:g} relative. The order of the difference (from a second run at twice the field) "
            "is information.", "",
            "| field | \\|e\\| over the points | worst relative difference | order | result |", "|---|---|---|---|---|"]
    for label in t.cases:
        e = np.linalg.norm(t.twin_error[label], axis=-1)
        out.append(f"| {label} | {_f(e.min(), 'um')} .. {_f(e.max(), 'um')} | {t.worst[label]:.2e} | "
                   f"{t.order[label]:.3f} | {_mark(t.worst[label] <= t.tolerance)} |")
    out += [""]
    en = getattr(v, "en_coverage", None)
    if en is not None:
        out += ["## 7. The task uncertainty against known truth (E_n coverage, reduced)", "",
                f"{en.checks[0].machines} virtual machines drawn from Table 1's {en.settings['values']} values measure "
                "three tasks on the twin (a 20 mm sphere's diameter, 25 points; a 104.9 mm distance between two "
                "gauge faces; a flat's position, 9 points), whose artefacts are exact: the true values are known. "
                "Each estimate's expanded uncertainty U (k = 2) is the virtual CMM's "
                "(`errors.metrology.task_uncertainty`, the machine's state of knowledge from Table 1, "
                f"{' / '.join(str(n) for n in sorted(set(en.settings['trials_nominal'].values())))} trials per task). E_n = (estimate − true) / U; the fraction "
                "with \\|E_n\\| ≤ 1 must lie in the 99 % interval of the count the statements claim (each U's own "
                "trials' fraction within U, 0.9545 for a normal output: a k = 2 statement is not a 95 % one). The full check "
                "(200 machines, uncalibrated and calibrated on the twin): `tetracmm uncertainty --validate`.", "",
                "| task | state | machines | fraction \\|E_n\\| ≤ 1 | 99 % interval | max \\|E_n\\| | median U | "
                "result |", "|---|---|---|---|---|---|---|---|"]
        median_u = en.to_dict()["median_U_m"]
        for c in en.checks:
            out.append(f"| {c.task} | {_STATE_NAMES.get(c.state, c.state)} | {c.machines} | {c.fraction_within:.3f} | "
                       f"{c.interval99[0]:.3f} .. {c.interval99[1]:.3f} | {float(abs(c.en).max()):.3f} | "
                       f"{_f(median_u[f'{c.task}/{c.state}'], 'um')} | {_mark(c.passed)} |")
        out.append("")
    out += ["## Figures", ""] + [f"![{title}]({name})" for title, name in figures.items()] + [""]
    return "\n".join(out)
