"""``biodyn reproduce gait-18seg``: the OpenSim example walk on biodyn's 18-segment, 57-DOF model, from markers.

Data: ``opensim_subject01_walk1`` (41 markers at 60 Hz, two force channels at 600 Hz, static trial; subject
mass and height read from ``gait2354/subject01_Setup_Scale.xml``: 72.6 kg, 1.8034 m).

Chain:

1. model ``build_18seg(height, mass)`` (de Leva + second scaling, seed 1); marker set ``opensim_gait`` calibrated
   on ``subject01_static.trc``;
2. IK (:func:`biodyn.kinematics.ik.solve_ik`) with OpenSim's IK task set and weights read from
   ``gait2354/subject01_Setup_IK.xml`` (markers OpenSim does not track — arms, temples — weight 0.1; every
   joint weakly held near neutral, λ = 1e-4 m²/rad², so the one-marker forefoot and the hands are determined —
   OpenSim's locked ``mtp_angle`` tasks are not copied: gait2354's mtp joint is not biodyn's hindfoot/forefoot
   split);
   ``ik_marker_rms_m`` / ``ik_marker_max_m`` are over OpenSim's tracked markers (its checklist), the all-marker
   figures are reported too;
3. coordinates low-passed at 6 Hz (the cut-off of OpenSim's ID set-up) in a chart about the middle frame,
   quintic-spline derivatives, OpenSim's ID window 0.4–1.6 s;
4. GRF assigned to hindfoot/forefoot automatically from the COP and foot positions;
5. bottom-up ID (measured GRF, spline accelerations) and the optimal accelerations (seed 0 in 3D) with ISO-GUM
   weights (plate resolution of seed 0, IK-residual covariance of the coordinates through the smoothing chain,
   and its propagation into the base rows through the analytic RNEA derivatives);
6. hip, knee and ankle flexion moments (the medio-lateral ``rz`` component of the spherical joints, in the child
   frame) vs OpenSim's ID output (gait2354 OutputReference) — a comparison across different models, reported.

Floors: ``ik_marker_rms_m`` ≤ 0.02, ``ik_marker_max_m`` ≤ 0.04, optimal residual RMS ≤ 10 % of the ID residual RMS
(force and moment).

Comparison with OpenSim's flexion moments (``opensim_coordinate_mapping``)
------------------------------------------------------------------------
The two models do not report the same number: each biodyn joint transmits a force ``F`` and a moment ``M_O`` about
its centre ``O`` (parent on child, ground axes; :func:`compute_joint_wrenches`), while an OpenSim coordinate ``c``
moves its child body with a twist per unit ``ċ`` — axis ``w`` and velocity ``v_P`` of the child origin ``P``. Its
generalized force is the power of the joint wrench on that twist (:func:`project_onto_coordinate`):

.. math:: τ_c = w·M_O + F·(v_P + w × (O − P)),

evaluated with biodyn's ``F, M_O`` and the twists of OpenSim's scaled ``subject01_simbody.osim`` at OpenSim's own IK
poses (:func:`compute_opensim_coordinate_twists`, central differences of the body placements in ``ċ``).
``moment_rms_diff_Nm`` (optimal and bottom-up accelerations, each coordinate) gives the RMS difference to OpenSim's ID
output for four variants that add the model differences one at a time:

1. ``biodyn_child_z_axis`` — biodyn's ``rz``, the joint moment along the *child* segment's z axis (the headline);
2. ``opensim_axis_biodyn_centre`` — ``w·M_O``: OpenSim's axis (the femur's z for the knee), biodyn's centre;
   ``rotation_about_child_long_axis_stance_deg`` is the stance-mean turn of the calibrated child frame about its
   long axis relative to the parent (intrinsic Z-X-Y angles of ``R_parentᵀ R_child``), which moves ``rz`` off
   OpenSim's axis;
3. ``opensim_axis_opensim_centre`` — the moment about OpenSim's child origin ``P``, ``v_P = 0``;
   ``joint_centre_offset_stance_mm`` is ``P − O`` in the lab, stance mean;
4. ``opensim_coordinate`` — the full map with ``v_P`` (OpenSim's knee centre moves along SimmSplines of
   ``knee_angle``, so its generalized force is the moment about the instantaneous centre of rotation).

``moment_rms_diff_stance_swing_Nm`` splits each RMS into stance (vertical GRF of that side > 20 N) and swing;
``moment_rms_diff_vs_opensim_parent_axis_Nm`` compares the joint moment along the *parent* segment's z axis (the
flexion axis of a joint coordinate system).

Calibration weights: the built-in ``opensim_gait`` marker set weighs the pelvis, knee and ankle landmarks 1000 : 1
against the cluster markers in the static fit, as OpenSim's marker placer does (``subject01_Setup_Scale.xml``; the
TOML's ``calibration_weight``, :func:`weigh_landmarks`). ``equal_weight_calibration`` repeats the chain with every
marker weighted alike in the static fit and reports the same comparisons. The measured figures are in
``results.json`` and the README; ``tests/reproduce/test_gait_18seg.py`` checks their ordering (the full mapping closer
to OpenSim
than the headline, equal weights turning the shank frames further) and the left/right mirror symmetry of the chain.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.inverse3d import compute_inverse_dynamics_3d
from biodyn.engines import ExternalWrench, load_opensim_model
from biodyn.errors import TimeAxisError
from biodyn.io import read_mot
from biodyn.io.opensim_setup import read_ik_task_weights, read_scale_subject
from biodyn.models.markersets import load_markerset, write_markerset_toml
from biodyn.pipeline import load_model, run_inverse_dynamics
from biodyn.progress import progress_counter
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json

__all__ = ["run", "compute_gait_18seg", "read_ik_task_weights", "read_subject", "FLOORS", "compute_joint_wrenches",
           "compute_opensim_coordinate_twists", "project_onto_coordinate", "compare_on_opensim_coordinates",
           "weigh_landmarks"]

DATASET = "opensim_subject01_walk1"
TIME_RANGE = (0.4, 1.6)
FLOORS = {"ik_marker_rms_m": 0.02, "ik_marker_max_m": 0.04, "optimal_over_id_residual": 0.10}
_FLEXION = {"hip_flexion": "hip", "knee_angle": "knee", "ankle_angle": "ankle"}
# OpenSim coordinate -> (child body of gait2354, biodyn joint)
_OSIM_CHILD = {"hip_flexion": "femur", "knee_angle": "tibia", "ankle_angle": "talus"}
_STANCE_N = 20.0


#: :func:`biodyn.io.opensim_setup.read_scale_subject`, under the name this module has always exported
read_subject = read_scale_subject


def compute_joint_wrenches(engine, q, v, a, /, *, wrenches, joints) -> dict:
    """Force and moment each joint transmits from its parent to the child subtree, in ground axes.

    Parameters
    ----------
    engine : PinocchioEngine
        Spherical joints (the 18-segment model).
    q, v, a : (N, nq), (N, nv), (N, nv) ndarray
        Configurations, velocities and accelerations (Pinocchio conventions).
    wrenches : sequence of Wrench
        External loads sampled at the N frames (``IdRun.wrenches``).
    joints : sequence of str
        Joint names of ``engine``.

    Returns
    -------
    dict
        ``{joint: {"centre": (N, 3) [m], "force": (N, 3) [N], "moment": (N, 3) [N·m] about the centre,
        "R_child": (N, 3, 3), "R_parent": (N, 3, 3)}}``, vectors in ground; ``R_*`` map segment axes to ground.

    Notes
    -----
    Pinocchio's RNEA leaves in ``data.f[j]`` the spatial force joint ``j`` transmits to its subtree, in the joint
    frame; the joint's generalized force is its angular part, so ``R_childᵀ moment`` equals the joint's slice of
    ``tau`` (the joint moments biodyn reports).
    """
    model, data = engine.model, engine.data
    ids = {j: model.getJointId(j) for j in joints}
    n = np.asarray(q).shape[0]
    out = {j: {"centre": np.zeros((n, 3)), "force": np.zeros((n, 3)), "moment": np.zeros((n, 3)),
               "R_child": np.zeros((n, 3, 3)), "R_parent": np.zeros((n, 3, 3))} for j in joints}
    for i in range(n):
        ext = [ExternalWrench(w.applied_to, force=w.force[i], moment=w.moment[i], point=w.point[i],
                              expressed_in=w.expressed_in, point_expressed_in=w.point_expressed_in) for w in wrenches]
        engine.inverse_dynamics(q[i], v[i], a[i], external=ext)
        for j, jid in ids.items():
            X, f, o = data.oMi[jid], data.f[jid], out[j]
            o["centre"][i] = X.translation
            o["force"][i] = X.rotation @ f.linear
            o["moment"][i] = X.rotation @ f.angular
            o["R_child"][i] = X.rotation
            o["R_parent"][i] = data.oMi[model.parents[jid]].rotation
    return out


def compute_opensim_coordinate_twists(model_path, coordinates, /, *, children, step_rad: float = 1e-6) -> dict:
    """Twist of a child body per unit rate of its OpenSim coordinate, at each pose of an IK result.

    Parameters
    ----------
    model_path : path
        ``.osim`` model (e.g. gait2354's scaled ``subject01_simbody.osim``).
    coordinates : TimeSeries
        One column per model coordinate, rotational ones in [rad] (``read_mot`` of OpenSim's IK ``.mot``).
    children : dict
        ``{coordinate: child body}``, e.g. ``{"knee_angle_r": "tibia_r"}``.
    step_rad : float
        Central-difference step [rad].

    Returns
    -------
    dict
        ``{coordinate: {"origin": (N, 3) [m], "axis": (N, 3) [rad per rad], "origin_velocity": (N, 3) [m per rad]}}``
        in ground: the child's origin ``P``, its angular velocity ``w`` and the velocity ``v_P`` of ``P`` per unit
        coordinate rate (all other coordinates fixed).

    Notes
    -----
    With ``R(c)``, ``P(c)`` the child's orientation and origin, ``[w]× = (∂R/∂c) Rᵀ`` and ``v_P = ∂P/∂c``, both by
    central differences of step ``h``: ``(X(c + h) − X(c − h)) / 2h`` (error O(h²)). For a custom joint whose child
    translates with the coordinate (gait2354's knee) ``v_P ≠ 0``.
    """
    model = load_opensim_model(model_path)
    state = model.initSystem()
    cs = model.getCoordinateSet()
    names = [cs.get(k).getName() for k in range(cs.getSize())]
    table = {nm: np.asarray(coordinates.get(nm), dtype=float) for nm in names}
    bodies = {c: model.getBodySet().get(b) for c, b in children.items()}

    def pose(body):
        X = body.getTransformInGround(state)
        p, R = X.p(), X.R()
        return np.array([p.get(k) for k in range(3)]), np.array([[R.get(r, k) for k in range(3)] for r in range(3)])

    def set_pose(i, coord=None, delta=0.0):
        for nm in names:
            cs.get(nm).setValue(state, float(table[nm][i] + (delta if nm == coord else 0.0)), False)
        model.realizePosition(state)

    n = coordinates.n_samples
    out = {c: {k: np.zeros((n, 3)) for k in ("origin", "axis", "origin_velocity")} for c in children}
    for i in range(n):
        set_pose(i)
        for c, b in bodies.items():
            out[c]["origin"][i] = pose(b)[0]
        for c, b in bodies.items():
            set_pose(i, c, step_rad)
            p1, R1 = pose(b)
            set_pose(i, c, -step_rad)
            p0, R0 = pose(b)
            W = (R1 - R0) @ (0.5 * (R1 + R0)).T / (2.0 * step_rad)
            out[c]["axis"][i] = 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])
            out[c]["origin_velocity"][i] = (p1 - p0) / (2.0 * step_rad)
    return out


def project_onto_coordinate(force, moment, centre, origin, axis, origin_velocity, /) -> np.ndarray:
    """Generalized force of a coordinate from a joint wrench: its power on the coordinate's unit-rate twist.

    Parameters
    ----------
    force, moment : (N, 3) ndarray
        Joint force [N] and moment [N·m] about ``centre`` (parent on child), ground axes.
    centre : (N, 3) ndarray
        Point ``O`` the moment is taken about [m].
    origin, axis, origin_velocity : (N, 3) ndarray
        The coordinate's child twist per unit rate (:func:`compute_opensim_coordinate_twists`): point ``P`` [m],
        angular velocity ``w``, velocity ``v_P`` of ``P`` [m].

    Returns
    -------
    (N,) ndarray
        ``τ = w·M_O + F·(v_P + w × (O − P))`` [N·m]: ``v_P + w × (O − P)`` is the velocity of the child point at
        ``O``, so ``τ`` does not depend on which point the twist is given at. For a hinge through ``O``
        (``v_P = w × (P − O)``) it is ``w·M_O``.
    """
    F, M, O, P, w, vP = (np.asarray(x, dtype=float)  # noqa: E741  (the symbols of the equation)
                         for x in (force, moment, centre, origin, axis, origin_velocity))
    return np.einsum("ij,ij->i", w, M) + np.einsum("ij,ij->i", F, vP + np.cross(w, O - P))


def compare_on_opensim_coordinates(engine, run, ref, folder, /) -> dict:
    """Split biodyn-vs-OpenSim flexion moment differences into axis, centre and moving-centre parts.

    Parameters
    ----------
    engine : PinocchioEngine
        The 18-segment model of ``run``.
    run : IdRun
        The optimal-accelerations run: ``q``, ``v``, ``a`` with the wrenches its solution applied
        (``run.inverse_dynamics.wrenches``), and ``a_measured`` with the measured ``run.wrenches`` (bottom-up).
    ref : TimeSeries
        OpenSim's ID output.
    folder : Path
        The data set folder (OpenSim's scaled model and IK result).

    Returns
    -------
    dict
        ``moment_rms_diff_Nm`` {"optimal", "bottom_up"} → coordinate → the four variants of the module docstring
        (``biodyn_child_z_axis`` is the headline comparison, ``opensim_coordinate`` the full mapping), their
        stance/swing split, the parent-axis comparison, joint-centre offsets and the rotation of each child segment
        about its long axis relative to the parent (stance means). RMS over OpenSim's ``ref.time`` (biodyn
        interpolated linearly, as in the headline).
    """
    from scipy.spatial.transform import Rotation

    gait = folder / "gait2354" / "OutputReference"
    joints = [f"{j}_{s}" for s in ("r", "l") for j in _FLEXION.values()]
    ik = read_mot(gait / "subject01_walk1_ik.mot")
    t = ref.time
    if ik.n_samples != t.size or not np.allclose(ik.time, t, atol=1e-4):
        raise TimeAxisError(f"{gait / 'subject01_walk1_ik.mot'}: expected the {t.size} times of OpenSim's ID output "
                            f"({t[0]:.4f}–{t[-1]:.4f} s), found {ik.n_samples} ({ik.time[0]:.4f}–{ik.time[-1]:.4f} s);"
                            " use the IK result the ID output was computed from")
    children = {f"{c}_{s}": f"{b}_{s}" for s in ("r", "l") for c, b in _OSIM_CHILD.items()}
    tw = compute_opensim_coordinate_twists(gait / "subject01_simbody.osim", ik, children=children)

    def at(x):
        flat = x.reshape(x.shape[0], -1)
        return np.stack([np.interp(t, run.time, flat[:, k]) for k in range(flat.shape[1])], 1).reshape(
            (t.size,) + x.shape[1:])

    def rms(e, sel=slice(None)):
        return float(np.sqrt(np.mean(e[sel] ** 2)))

    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    stance = {}
    for side in ("r", "l"):
        fy = sum(w.force[:, 1] for w in run.wrenches if w.applied_to.endswith(f"_{side}"))
        stance[side] = np.interp(t, run.time, fy) > _STANCE_N
    out: dict[str, Any] = {"moment_rms_diff_Nm": {}, "moment_rms_diff_stance_swing_Nm": {},
           "moment_rms_diff_vs_opensim_parent_axis_Nm": {}, "joint_centre_offset_stance_mm": {},
           "rotation_about_child_long_axis_stance_deg": {}}
    for label, acc, wrenches in (("optimal", run.a, run.inverse_dynamics.wrenches),
                                 ("bottom_up", run.a_measured, run.wrenches)):
        jw = compute_joint_wrenches(engine, run.q, run.v, acc, wrenches=wrenches, joints=joints)
        steps, split, parent = {}, {}, {}
        for side in ("r", "l"):
            for osim, joint in _FLEXION.items():
                c, j = f"{osim}_{side}", f"{joint}_{side}"
                own = {k: np.interp(t, run.time, dot(jw[j]["moment"], jw[j][f"R_{k}"][:, :, 2]))
                       for k in ("child", "parent")}  # interpolated as the headline is
                w, o, y = {k: at(v) for k, v in jw[j].items()}, tw[c], ref.get(f"{c}_moment")
                P = o["origin"]
                variants = {
                    "biodyn_child_z_axis": own["child"],
                    "opensim_axis_biodyn_centre": dot(w["moment"], o["axis"]),
                    "opensim_axis_opensim_centre": project_onto_coordinate(w["force"], w["moment"], w["centre"], P,
                                                                           o["axis"], np.zeros_like(P)),
                    "opensim_coordinate": project_onto_coordinate(w["force"], w["moment"], w["centre"], P,
                                                                  o["axis"], o["origin_velocity"]),
                }
                steps[c] = {k: rms(v - y) for k, v in variants.items()}
                split[c] = {k: {"stance": rms(v - y, stance[side]), "swing": rms(v - y, ~stance[side])}
                            for k, v in variants.items()}
                parent[c] = rms(own["parent"] - y)
                if label == "optimal":
                    st = stance[side]
                    out["joint_centre_offset_stance_mm"][j] = (1000.0 * (P - w["centre"])[st].mean(axis=0)).tolist()
                    rel = np.einsum("nji,njk->nik", w["R_parent"][st], w["R_child"][st])
                    out["rotation_about_child_long_axis_stance_deg"][j] = float(
                        np.degrees(Rotation.from_matrix(rel).as_euler("ZXY")[:, 2]).mean())
        out["moment_rms_diff_Nm"][label] = steps
        out["moment_rms_diff_stance_swing_Nm"][label] = split
        out["moment_rms_diff_vs_opensim_parent_axis_Nm"][label] = parent
    out["stance_threshold_N"] = _STANCE_N
    out["method"] = ("biodyn's joint wrenches (parent on child) projected on the unit-rate twists of OpenSim's scaled "
                     "gait2354 coordinates at OpenSim's IK poses; offsets: OpenSim's child origin minus biodyn's "
                     "joint centre in the lab, mean over the stance frames (vertical GRF of that side > 20 N)")
    return out


def weigh_landmarks(markerset, placer_weights, /):
    """``markerset`` with OpenSim's marker-placer weights as the calibration weights of its anatomical landmarks.

    Parameters
    ----------
    markerset : MarkerSet
        E.g. ``load_markerset("opensim_gait")``.
    placer_weights : dict
        Marker → weight of the MarkerPlacer's ``IKMarkerTask`` entries of an OpenSim Scale set-up
        (:func:`read_ik_task_weights` of ``subject01_Setup_Scale.xml``: 1000 for the landmarks, 1 for the clusters).

    Returns
    -------
    MarkerSet
        ``calibration_weight`` = the placer weight for markers weighted above 1 that are not on a foot segment. Heel
        and toe tip are left out: their offsets from the ankle depend on a foot geometry the 18-segment model does
        not scale, and on subject01 weighting them pitches the calibrated standing foot by 18–28°.
    """
    from dataclasses import replace

    def landmark(m):
        return placer_weights.get(m.name, 1.0) > 1.0 and not m.segment.startswith(("hindfoot", "forefoot"))

    return replace(markerset, markers=tuple(replace(m, calibration_weight=placer_weights[m.name]) if landmark(m)
                                            else m for m in markerset.markers))


def _run_chain(folder, task, /, *, markerset="opensim_gait"):
    """Steps 1–5 of the module docstring: (LoadedModel, IdRun)."""
    exp = folder / "experimental"
    height_m, mass_kg = read_subject(folder / "gait2354" / "subject01_Setup_Scale.xml")
    lm = load_model("18seg", height_m=height_m, mass_kg=mass_kg, static=exp / "subject01_static.trc",
                    markerset=markerset)
    weights = {n: task.get(n, 0.1) for n in lm.markerset.names}
    run = run_inverse_dynamics(lm, grf=exp / "subject01_walk1_grf.mot", method="optimal",
                               markers=exp / "subject01_walk1.trc", filter_method="butterworth", cutoff_hz=6.0,
                               time_range=TIME_RANGE, marker_weights=weights, prior_weight=1e-4)
    return lm, run


def _flexion_diffs(results_by_label, time, ref, /) -> dict:
    """RMS [N·m] of (biodyn rz − OpenSim) per coordinate and label, biodyn interpolated at ``ref.time``."""
    return {label: {f"{osim}_{side}": float(np.sqrt(np.mean(
        (np.interp(ref.time, time, res.joint_moments[f"{joint}_{side}"][:, 2]) - ref.get(f"{osim}_{side}_moment"))
        ** 2))) for side in ("r", "l") for osim, joint in _FLEXION.items()} for label, res in results_by_label.items()}


def _ik_window_errors(run, task, /):
    ik = run.ik
    tracked = [i for i, n in enumerate(ik.marker_names) if n in task]
    in_win = (ik.coordinates.time >= TIME_RANGE[0] - 1e-9) & (ik.coordinates.time <= TIME_RANGE[1] + 1e-9)
    return tracked, in_win, ik.marker_errors[:, tracked]


def compute_gait_18seg(data=None, /):
    """Run the chain of the module docstring; returns (results dict, IdRun, OpenSim reference TimeSeries)."""
    import tempfile

    folder = Path(data) if data is not None else dataset_path(DATASET)
    task = read_ik_task_weights(folder / "gait2354" / "subject01_Setup_IK.xml")
    lm, run = _run_chain(folder, task)
    bu = compute_inverse_dynamics_3d(lm.engine, run.q, run.v, run.a_measured, wrenches=run.wrenches,
                                     method="bottom-up", time=run.time)
    td = compute_inverse_dynamics_3d(lm.engine, run.q, run.v, run.a_measured, method="top-down", time=run.time)
    corr = compute_inverse_dynamics_3d(lm.engine, run.q, run.v, run.a_measured, wrenches=run.wrenches,
                                       method="corrected", time=run.time)
    ik = run.ik
    tracked, in_win, e_tr = _ik_window_errors(run, task)
    e_win = e_tr[in_win]

    def rms_of(res):
        f, m = res.residual_norms()
        return {"force_N": float(np.sqrt(np.mean(f**2))), "moment_Nm": float(np.sqrt(np.mean(m**2)))}

    res_id, res_opt = rms_of(bu), rms_of(run.inverse_dynamics)
    ref = read_mot(folder / "gait2354" / "OutputReference" / "ResultsInverseDynamics" / "inverse_dynamics.sto",
                   rotational=())
    diffs = _flexion_diffs({"optimal": run.inverse_dynamics, "id": bu}, run.time, ref)
    peaks = {f"{osim}_{side}": float(np.abs(ref.get(f"{osim}_{side}_moment")).max())
             for side in ("r", "l") for osim in _FLEXION}
    # the same chain with every marker weighted alike in the static calibration (no landmark weights)
    from dataclasses import replace

    base = load_markerset("opensim_gait")
    equal = replace(base, markers=tuple(replace(m, calibration_weight=None) for m in base.markers))
    with tempfile.TemporaryDirectory() as tmp:
        lm_w, run_w = _run_chain(folder, task, markerset=str(write_markerset_toml(Path(tmp) / "equal.toml", equal)))
    map_w = compare_on_opensim_coordinates(lm_w.engine, run_w, ref, folder)
    _, in_w, e_w = _ik_window_errors(run_w, task)
    equal_variant = {
        "calibration_weights": "all markers alike (their IK weight)",
        "moment_rms_diff_vs_opensim_Nm": _flexion_diffs({"optimal": run_w.inverse_dynamics}, run_w.time,
                                                        ref)["optimal"],
        "ik_marker_rms_m": float(np.sqrt(np.nanmean(e_w[in_w] ** 2))),
        "ik_marker_max_m": float(np.nanmax(e_w[in_w])),
        "calibration_rms_before_m": lm_w.info["calibration_rms_before_m"],
        "opensim_coordinate_mapping_optimal_Nm": map_w["moment_rms_diff_Nm"]["optimal"],
        "joint_centre_offset_stance_mm": map_w["joint_centre_offset_stance_mm"],
        "rotation_about_child_long_axis_stance_deg": map_w["rotation_about_child_long_axis_stance_deg"],
    }
    ratio = {k: res_opt[k] / res_id[k] for k in res_id}
    mapping = compare_on_opensim_coordinates(lm.engine, run, ref, folder)
    results = {
        "reproduction": "gait-18seg",
        "data": DATASET,
        "model": {"name": "18seg", "nq": int(lm.engine.nq), "nv": int(lm.engine.nv), **lm.info},
        "time_range_s": [float(run.time[0]), float(run.time[-1])],
        "n_frames": int(run.time.size),
        "ik_marker_rms_m": float(np.sqrt(np.nanmean(e_win**2))),
        "ik_marker_max_m": float(np.nanmax(e_win)),
        "ik_markers_tracked": [ik.marker_names[i] for i in tracked],
        "ik_marker_rms_all_markers_m": float(np.sqrt(np.nanmean(ik.marker_errors[in_win] ** 2))),
        "ik_marker_max_all_markers_m": float(np.nanmax(ik.marker_errors[in_win])),
        "ik_marker_rms_whole_trial_m": float(np.sqrt(np.nanmean(e_tr**2))),
        "residual_rms": {"id": res_id, "optimal": res_opt, "top_down": rms_of(td), "corrected_seed1": rms_of(corr)},
        "residual_ratio_optimal_over_id": ratio,
        "moment_rms_diff_vs_opensim_Nm": diffs["optimal"],
        "moment_rms_diff_vs_opensim_bottom_up_Nm": diffs["id"],
        "opensim_peak_abs_moment_Nm": peaks,
        "floors": FLOORS,
        "pass": {"ik_marker_rms_m": bool(np.sqrt(np.nanmean(e_win**2)) <= FLOORS["ik_marker_rms_m"]),
                 "ik_marker_max_m": bool(np.nanmax(e_win) <= FLOORS["ik_marker_max_m"]),
                 "optimal_residual_force": bool(ratio["force_N"] <= FLOORS["optimal_over_id_residual"]),
                 "optimal_residual_moment": bool(ratio["moment_Nm"] <= FLOORS["optimal_over_id_residual"])},
        "filters": run.filters,
        "opensim_coordinate_mapping": mapping,
        "calibration_weights": {m.name: m.calibration_weight for m in lm.markerset.markers
                                if m.calibration_weight is not None},
        "equal_weight_calibration": equal_variant,
        "notes": ["Flexion moments are the rz (medio-lateral) components of biodyn's spherical-joint moments in the "
                  "child segment frame; OpenSim's are generalized forces of gait2354's hinge/Euler coordinates on a "
                  "different skeleton — agreement is indicative, not a floor.",
                  "opensim_coordinate_mapping: biodyn's joint wrenches projected on OpenSim's own coordinate twists "
                  "(axis, joint centre, moving knee centre, at OpenSim's IK poses) reproduce OpenSim's knee and ankle "
                  "moments to a few N·m; the knee difference is the axis (the calibrated shank frame is turned about "
                  "its long axis relative to the thigh), the joint-centre location and OpenSim's moving knee centre, "
                  "not the dynamics (module docstring)."],
    }
    return results, run, ref


def run(*, out, data=None, seeds=1, quiet=False):
    """Entry point of ``biodyn reproduce gait-18seg``: writes ``OUT/results.json`` and ``OUT/report.html``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with progress_counter(description="gait-18seg: IK + ID, report (stages)", total=2, quiet=quiet) as stage:
        results, idrun, ref = compute_gait_18seg(data)
        stage()
        results["seeds_unused"] = int(seeds)
        write_json(out / "results.json", results)
        _write_report(out, results, idrun, ref)
        stage()
    if not quiet:
        r = results["residual_rms"]
        print(f"gait-18seg: IK RMS {results['ik_marker_rms_m'] * 1000:.1f} mm, max "
              f"{results['ik_marker_max_m'] * 1000:.1f} mm; pelvis residual RMS ID {r['id']['force_N']:.1f} N / "
              f"{r['id']['moment_Nm']:.1f} N·m, optimal {r['optimal']['force_N']:.2f} N / "
              f"{r['optimal']['moment_Nm']:.2f} N·m -> {out / 'results.json'}")
    return results


def _write_report(out, results, idrun, ref):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for row, side in enumerate(("r", "l")):
        for col, (osim, joint) in enumerate(_FLEXION.items()):
            ax = axes[row, col]
            ax.plot(ref.time, ref.get(f"{osim}_{side}_moment"), "k", label="OpenSim gait2354")
            ax.plot(idrun.time, idrun.inverse_dynamics.joint_moments[f"{joint}_{side}"][:, 2],
                    label="biodyn 18seg optimal")
            ax.set_title(f"{osim}_{side} [N·m]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    f, m = idrun.inverse_dynamics.residual_norms()
    fig2, ax2 = plt.subplots(1, 2, figsize=(10, 3))
    ax2[0].plot(idrun.time, np.linalg.norm(idrun.optimal.residual_before[:, :3], axis=1), label="ID")
    ax2[0].plot(idrun.time, f, label="optimal")
    ax2[0].set_title("pelvis residual force [N]")
    ax2[1].plot(idrun.time, np.linalg.norm(idrun.optimal.residual_before[:, 3:], axis=1), label="ID")
    ax2[1].plot(idrun.time, m, label="optimal")
    ax2[1].set_title("pelvis residual moment [N·m]")
    ax2[0].legend()
    fig2.tight_layout()
    rows = [[k, results[k], results["floors"][k], results["pass"][k]] for k in ("ik_marker_rms_m", "ik_marker_max_m")]
    r = results["residual_rms"]
    rows += [["residual force RMS [N] ID / optimal", f"{r['id']['force_N']:.2f} / {r['optimal']['force_N']:.3f}",
              "optimal ≤ 10 % of ID", results["pass"]["optimal_residual_force"]],
             ["residual moment RMS [N·m] ID / optimal", f"{r['id']['moment_Nm']:.2f} / {r['optimal']['moment_Nm']:.3f}",
              "optimal ≤ 10 % of ID", results["pass"]["optimal_residual_moment"]]]
    lw = results["equal_weight_calibration"]["moment_rms_diff_vs_opensim_Nm"]
    diffs = [[k, v, lw[k], results["opensim_peak_abs_moment_Nm"][k]]
             for k, v in results["moment_rms_diff_vs_opensim_Nm"].items()]
    mapping = results["opensim_coordinate_mapping"]["moment_rms_diff_Nm"]
    variants = list(next(iter(mapping["optimal"].values())))
    steps = [[f"{c} ({label})", *(f"{v[k]:.2f}" for k in variants)] for label in ("optimal", "bottom_up")
             for c, v in mapping[label].items()]
    write_report(out / "report.html", title="gait-18seg: OpenSim walk on the 18-segment model", sections=[
        Section("Floors", table_html(rows, header=["quantity", "value", "floor", "pass"])),
        Section("Pelvis residuals", "", [fig2], ["bottom-up ID vs optimal accelerations"]),
        Section("Flexion moments vs OpenSim", table_html(diffs, header=[
            "coordinate", "RMS diff [N·m]", "RMS diff, equal-weight calibration [N·m]",
            "OpenSim peak |M| [N·m]"]), [fig],
                ["biodyn 18seg (optimal accelerations) vs OpenSim gait2354 ID"]),
        Section("biodyn's joint wrenches on OpenSim's coordinates",
                "<p>RMS difference [N·m] to OpenSim's ID as biodyn's joint moment is taken along OpenSim's axis, "
                "about OpenSim's joint centre, and with OpenSim's moving knee centre (module docstring).</p>"
                + table_html(steps, header=["coordinate", *variants])),
    ])
    plt.close("all")
