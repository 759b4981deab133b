"""Figures of a tracking run in the form of Cuadrado et al. (2014), Figs. 4–8 (matplotlib imported on use).

Each function takes a :class:`~biodyn.simulation.tracking.TrackingRun` of the 18-segment model and returns a
matplotlib Figure (embed it with :func:`biodyn.report.html.write_report`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["plot_sagittal_angles", "plot_position_errors", "plot_actuation_errors"]

_LEGS = ("thigh", "shank", "hindfoot", "forefoot")
_SAGITTAL = (("hip", "thigh"), ("knee", "shank"), ("ankle", "hindfoot"))


def _sagittal_angles(engine, q, segment):
    """Flexion (rotation-vector component about the lateral z axis) of the joint carrying ``segment`` [deg]."""
    import pinocchio as pin
    from scipy.spatial.transform import Rotation

    m = engine.model
    j = m.frames[m.getFrameId(segment, pin.FrameType.BODY)].parentJoint
    iq = m.joints[j].idx_q
    return np.degrees(Rotation.from_quat(q[:, iq:iq + 4]).as_rotvec()[:, 2])


def plot_sagittal_angles(engine, run, title, /):
    """Seed Fig. 4: sagittal hip, knee, ankle angles of both legs, simulated (FDA) over the reference (IDA)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    frac, t = run.fraction_of_cycle, run.simulation.time
    per_s = (frac[1] - frac[0]) / (t[1] - t[0]) if len(t) > 1 else 0.0
    pct_sim = 100 * frac
    pct_ref = 100 * (frac[0] + (run.reference.time - t[0]) * per_s)
    for row, side in enumerate(("r", "l")):
        for col, (joint, seg) in enumerate(_SAGITTAL):
            ax = axes[row, col]
            ax.plot(pct_ref, _sagittal_angles(engine, run.reference.q, f"{seg}_{side}"), "k--", lw=1.2, label="IDA")
            ax.plot(pct_sim, _sagittal_angles(engine, run.simulation.q, f"{seg}_{side}"), "C3", lw=1.2, label="FDA")
            ax.set_title(f"{joint} {'right' if side == 'r' else 'left'}", fontsize=9)
            if row == 1:
                ax.set_xlabel("% gait cycle")
            if col == 0:
                ax.set_ylabel("flexion [deg]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _fig_three_panels(run, title, top, top_label, per_side, side_label):
    """Top panel: the lumbar quantity's 3 components; then one panel per leg (left, right)."""
    import matplotlib.pyplot as plt

    pct = 100 * run.fraction_of_cycle
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for i, lab in enumerate(("x (forward)", "y (up)", "z (right)")):
        axes[0].plot(pct, top[:, i], label=lab)
    axes[0].set_ylabel(top_label)
    axes[0].legend(fontsize=8, ncol=3)
    for ax, side in zip(axes[1:], ("l", "r")):
        for name, series in per_side(side):
            ax.plot(pct, series, label=name)
        ax.set_ylabel(f"{'left' if side == 'l' else 'right'} leg {side_label}")
        ax.legend(fontsize=8, ncol=4)
    axes[-1].set_xlabel("% gait cycle")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_position_errors(run, title, /):
    """Seed Figs. 5/7: lumbar-point position error and leg segment orientation errors vs % of the cycle."""
    e = run.errors

    def legs(side):
        return [(f"{s}_{side}", e.orientation_error[:, e.segment_names.index(f"{s}_{side}")]) for s in _LEGS]

    return _fig_three_panels(run, title, e.position_error, "lumbar point [m]", legs, "angle [rad]")


def plot_actuation_errors(run, title, /):
    """Seed Figs. 6/8: lumbar reaction force error and lower-limb joint torque errors vs % of the cycle."""
    e = run.errors

    def legs(side):
        return [(j, e.torque_error[:, k]) for k, j in enumerate(e.lower_limb_joints) if j.endswith(f"_{side}")]

    return _fig_three_panels(run, title, e.reaction_force_error, "lumbar reaction [N] (pelvis frame)", legs,
                             "|Δtorque| [N·m]")
