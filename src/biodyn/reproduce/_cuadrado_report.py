"""HTML report of the Cuadrado et al. reproduction: figures equivalent to the seed's Figs. 4–8 and the run table."""
from __future__ import annotations

from biodyn.report.html import Section, table_html, write_report
from biodyn.simulation.figures import plot_actuation_errors, plot_position_errors, plot_sagittal_angles

__all__ = ["write_cuadrado_report"]

def _fig_sweep(records):
    import matplotlib.pyplot as plt

    keys = (("max_position_error_m", "lumbar position [m]"), ("max_orientation_error_rad", "segment angle [rad]"),
            ("max_reaction_force_error_N", "lumbar force [N]"), ("max_torque_error_Nm", "lower-limb torque [N·m]"))
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4))
    for ref_kind, method, ls in (("bspline", "trapezoidal", "-"), ("trapezoidal", "trapezoidal", ":"),
                                 ("bspline", "rk4", "--")):
        for dt, c in ((0.001, "C0"), (0.01, "C1")):
            rs = sorted([r for r in records if r["drive"] == "ctc" and r["dt_s"] == dt and r["reference"] == ref_kind
                         and r["method"] == method], key=lambda r: r["gain"])
            if not rs:
                continue
            for ax, (k, lab) in zip(axes, keys):
                ax.loglog([r["gain"] for r in rs], [max(r[k], 1e-17) for r in rs], ls, color=c, marker="o", ms=3,
                          label=f"{ref_kind}, {method}, dt={dt * 1e3:g} ms")
                ax.set_xlabel("c_p [1/s²]")
                ax.set_title(lab, fontsize=9)
    axes[0].legend(fontsize=7)
    fig.suptitle("Computed-torque control: maximum errors against the ID reference vs gain (c_d = 2√c_p)", fontsize=10)
    fig.tight_layout()
    return fig


def _table(records):
    rows = []
    for r in records:
        div = "—" if r["diverged_at_fraction_of_cycle"] is None else (
            f"{100 * r['diverged_at_fraction_of_cycle']:.1f} % ({r['diverged_where']})")
        gain = "" if r["gain"] is None else f"{r['gain']:g}"
        variant = "" if r.get("gain_table") in (None, "table_i") else f" ({r['gain_table']})"
        rows.append([r["reference"], r["method"], r["drive"] + variant, f"{r['dt_s'] * 1e3:g} ms", gain,
                     "yes" if r["completed"] else "no", div, r["max_position_error_m"], r["max_orientation_error_rad"],
                     r["max_reaction_force_error_N"], r["max_torque_error_Nm"], r["wall_time_s"]])
    return table_html(rows, header=["reference", "integrator", "drive", "dt", "gain", "completed",
                                    "diverged at (where)",
                                    "max pos. err [m]", "max angle err [rad]", "max force err [N]",
                                    "max torque err [N·m]", "wall [s]"], fmt="{:.3g}")


def _floors_html(floors):
    import html

    parts = []
    for ref_kind, checks in floors.items():
        items = []
        for name, c in checks.items():
            if "met" in c:
                ok = c["met"]
            else:
                ok = c.get("completed", True) and all(v["met"] for v in c.values() if isinstance(v, dict))
            cls = "pass" if ok else "fail"
            detail = "; ".join(f"{k}: {v['measured']:.3g} (≤ {v['floor']:g})" for k, v in c.items()
                               if isinstance(v, dict))
            items.append(f'<li><span class="{cls}">{"met" if ok else "NOT met"}</span> {html.escape(name)} '
                         f'{html.escape(detail)}</li>')
        parts.append(f"<h3>reference = {html.escape(ref_kind)}</h3><ul>{''.join(items)}</ul>")
    return "".join(parts)


def _outcome(r):
    if r["completed"]:
        return (f"completes; {r['max_position_error_m']:.1e} m, {r['max_orientation_error_rad']:.1e} rad, "
                f"{r['max_reaction_force_error_N']:.1e} N, {r['max_torque_error_Nm']:.1e} N·m")
    return f"stops at {100 * r['diverged_at_fraction_of_cycle']:.0f} % of the cycle ({r['diverged_where']})"


def _comparison_html(records):
    """The seed's statements beside the measured runs (B-spline reference, trapezoidal rule)."""

    def get(drive, dt, gain=None, method="trapezoidal", table="table_i"):
        for r in records:
            if (r["reference"], r["method"], r["drive"], r["dt_s"]) == ("bspline", method, drive, dt) and (
                    gain is None or r["gain"] == gain) and r.get("gain_table") in (None, table):
                return r
        return None

    rows = [
        ["open loop, 10 ms", "completely unstable", _outcome(get("open-loop", 0.01))],
        ["open loop, 1 ms", "reproduces the motion until 90 % of the cycle, then drifts away",
         _outcome(get("open-loop", 0.001))],
        ["PD + ID, 10 ms", "completely unstable", _outcome(get("pd", 0.01))],
        ["PD + ID, 1 ms", "entire motion; ~1e-7 m, ~1e-5 rad, ~1e-2 N, ~1e-4 N·m", _outcome(get("pd", 0.001))],
        ["PD + ID, 1 ms, RK4 (not in the seed)", "—", _outcome(get("pd", 0.001, method="rk4"))],
        ["PD + ID, 1 ms, Table I form with K_d = 2√K_p and neck ×3 (not in the seed)", "—",
         _outcome(get("pd", 0.001, table="table_i_damped"))],
        ["PD + ID, 1 ms, Table I form tuned for this trial (not in the seed)", "—",
         _outcome(get("pd", 0.001, table="table_i_tuned"))],
        ["CTC c_p = 1e3, 10 ms", "completes; accurate positions, relevant force/torque errors",
         _outcome(get("ctc", 0.01, 1e3))],
        ["CTC c_p = 1e3, 1 ms", "~1e-6 m, ~1e-4 rad, ~1 N, ~1e-1 N·m", _outcome(get("ctc", 0.001, 1e3))],
    ]
    return table_html(rows, header=["run", "Cuadrado et al. (seed, Sec. IV)", "this reproduction (B-spline reference)"])


def _pd_analysis_html(an):
    """The PD floors against the trapezoidal rule's own error at 1 ms (``results["pd_floor_analysis"]``)."""
    import html

    sc, cv, fl = an["trapezoidal_error_scale_1ms"], an["pd_trapezoidal_step_convergence"], an["floors"]
    orders = ", ".join(f"{o:.2f}" for o in cv["observed_order"]["max_torque_error_Nm"] if o is not None)
    ctc, rk4 = an["ctc_trapezoidal_1ms_cp1e5"], an["pd_rk4_1ms"]
    text = (f"<p><b>PD at 1 ms and the trapezoidal rule.</b> Along the B-spline reference the rule's own global error "
            f"(prescribed acceleration, no feedback) is h²/6·|a(t) − a(t₀)| up to {sc['oscillating_rad']:.1e} rad "
            f"({sc['oscillating_segment']}) and {sc['oscillating_m']:.1e} m at the lumbar point, plus a drift "
            f"h²/12·|ȧ(t₀)|·T up to {sc['drift_rad']:.1e} rad and {sc['drift_m']:.1e} m — already above the seed's "
            f"{fl['max_orientation_error_rad']:g} rad and {fl['max_position_error_m']:g} m. Table I's gains are too "
            f"weak to remove it, and with its light damping some modes amplify it; the PD errors fall as h² (observed "
            f"orders of the torque error between 1, 0.5 and 0.25 ms: {orders}). A controller fast enough to cancel "
            f"the rule's error pays it in actuation: computed-torque control at c_p = 1e5 keeps "
            f"{ctc['max_reaction_force_error_N']:.1e} N and {ctc['max_torque_error_Nm']:.1e} N·m against the floors "
            f"{fl['max_reaction_force_error_N']:g} N and {fl['max_torque_error_Nm']:g} N·m.</p>") if ctc else ""
    damped = an.get("pd_damped_table_trapezoidal_1ms")
    if damped:
        text += (f"<p>Stabilising the loop without leaving Table I's form ({html.escape(damped['table'])}) removes "
                 f"the amplification but not the rule's error: {_errors(damped)} with the trapezoidal rule at "
                 f"1 ms.</p>")
    tuned = an.get("pd_tuned_table_trapezoidal_1ms")
    if tuned:
        text += (f"<p>Tuning Table I's form for this trial (K_p = 350, K_d = 1, lumbar ratios in Table I's "
                 f"proportions, one kp/kd ratio pair per segment group; Nelder–Mead on the worst error/floor, "
                 f"{tuned['runs_in_this_search']} runs here after an offline search of 1 150) reaches "
                 f"{_errors(tuned)}: worst error/floor {tuned['worst_error_over_floor']:.2f}, against "
                 f"{tuned['table_i_worst_error_over_floor']:.0f} with Table I verbatim. The best tables are almost "
                 f"pure damping on the lower limbs — stiffer ones spend the rule's error as torque, softer ones leave "
                 f"it in the motion — and no table found meets the four floors together at 1 ms."
                 + (f" The same table at 0.5 ms (the rule's error ÷ 4): {_errors(tuned['at_0.5ms'])}"
                    f"{' — every floor met' if tuned['at_0.5ms']['met'] else ''}." if tuned.get("at_0.5ms") else "")
                 + "</p>")
    if rk4:
        text += (f"<p>With RK4 (O(h⁴)) at the same 1 ms step, the same Table I PD and the same reference: "
                 f"{_errors(rk4)}.</p>")
    return text


def _errors(m):
    return (f"{m['max_position_error_m']:.1e} m, {m['max_orientation_error_rad']:.1e} rad, "
            f"{m['max_reaction_force_error_N']:.1e} N, {m['max_torque_error_Nm']:.1e} N·m")


def write_cuadrado_report(path, results, runs, cycle, engine, /):
    """Write the self-contained report (figures embedded) to ``path``."""
    import html

    engine_runs, eng = runs, engine
    records = results["runs"]
    subj = results["reference_source"]["subject"]
    sections = []
    figs = []
    caps = []
    for ref_kind in ("bspline", "trapezoidal"):
        r = engine_runs.get((ref_kind, "open-loop", 0.001, None, "trapezoidal"))
        if r is not None:
            where = ("completed" if r.simulation.completed else
                     f"stopped at {100 * r.diverged_at_fraction_of_cycle:.0f} % of the cycle "
                     f"({r.simulation.diverged_coordinate})")
            figs.append(plot_sagittal_angles(
                eng, r, f"Open loop (ID actuation), dt = 1 ms, reference = {ref_kind}: {where}"))
            caps.append(f"Fig. 4 equivalent ({ref_kind}): sagittal hip, knee and ankle angles, FDA vs IDA.")
    sections.append(Section("Method a — ID actuation as input (Fig. 4)", "<p>Open-loop runs stop when a coordinate's "
                            "tracking error exceeds 0.1 m / 0.5 rad; the table gives when and where.</p>", figs, caps))
    for drive, gain, label, fign in (("pd", 350.0, "Method b — PD + ID actuation (Figs. 5–6)", (5, 6)),
                                     ("ctc", 1e3, "Method c — computed-torque control, c_p = 1e3 (Figs. 7–8)", (7, 8))):
        figs, caps = [], []
        for ref_kind, method in (("bspline", "trapezoidal"), ("trapezoidal", "trapezoidal"), ("bspline", "rk4")):
            r = engine_runs.get((ref_kind, drive, 0.001, gain, method))
            if r is None:
                continue
            what = f"reference = {ref_kind}, {method}"
            figs.append(plot_position_errors(r, f"{drive}, dt = 1 ms, {what}: FDA − IDA, position level"))
            caps.append(f"Fig. {fign[0]} equivalent ({what}): lumbar-point error and leg segment angle errors.")
            figs.append(plot_actuation_errors(r, f"{drive}, dt = 1 ms, {what}: FDA − IDA, force/torque level"))
            caps.append(f"Fig. {fign[1]} equivalent ({what}): lumbar reaction force and lower-limb torque errors.")
        sections.append(Section(label, "", figs, caps))
    sections.append(Section("Computed-torque gain sweep", "", [_fig_sweep(records)],
                            ["Maximum errors vs c_p for both steps, both references and the trapezoidal rule / RK4."]))
    ns = results["pd_neck_stability"]
    neck = (f"<p>PD with Table I gains: the neck gain 0.009·K_p·m_neck = {ns['kp_neck_Nm_per_rad']:.2f} N·m/rad is "
            f"{'above' if ns['stable'] else 'below'} the gravitational negative stiffness of the neck's absolute angle "
            f"(head of {ns['head_mass_kg']:.2f} kg carried {ns['neck_length_m'] * 100:.1f} cm above the neck joint): "
            f"{ns['gravity_negative_stiffness_Nm_per_rad']:.2f} N·m/rad, so with the B-spline reference the neck's "
            f"small integration errors {'decay' if ns['stable'] else 'grow slowly'} and dominate the PD orientation "
            f"errors; the next largest are the feet's (weakly damped PD modes excited by the rule's O(h²) "
            f"defect).</p>")
    sections.insert(0, Section("The seed's findings beside ours", _comparison_html(records)))
    sections.append(Section("Floors of the issue", neck + _pd_analysis_html(results["pd_floor_analysis"])
                            + _floors_html(results["floors"])))
    sections.append(Section("All runs", _table(records)))
    src = results["reference_source"]
    intro = (f"<p>Trial subject01_walk1 ({subj['mass_kg']} kg, {subj['height_m']} m), gait cycle "
             f"{cycle.start_s:.4f}–{cycle.end_s:.4f} s (right heel strike to right heel strike), simulated to the "
             f"next left toe-off at {100 * results['gait_cycle']['simulated_end_fraction']:.0f} % of the cycle, on "
             f"the 18-segment 57-DOF model, implicit trapezoidal rule.</p><p><b>Reference kinematics:</b> "
             f"{html.escape(src['source'])} {html.escape(src['bspline'])}.</p><p><b>Two references.</b> "
             f"<i>bspline</i>: the B-spline motion and its ID at the integration instants (the seed's procedure; the "
             f"integrator's O(h²) error is part of the result). <i>trapezoidal</i>: the same accelerations integrated "
             f"by the trapezoidal rule on the step grid, an exact discrete solution of the simulation driven by the "
             f"ID actuation; errors then show only instability, round-off and Newton tolerance.</p>")
    write_report(path, title="Cuadrado et al. — forward-dynamics tracking of measured gait", sections=sections,
                 intro_html=intro)
