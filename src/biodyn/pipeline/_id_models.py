"""The models of ``biodyn id`` and what each kind does at each stage.

* :func:`load_model` — an ``.osim`` file (OpenSim engine) or the built-in ``18seg`` (Pinocchio; scaled from height
  and mass, segment lengths from a Plug-in Gait C3D, marker set calibrated from a static trial when one is given),
  as a :class:`LoadedModel`; :func:`reload_model` rebuilds the model of a finished run.
* :class:`_ModelOps` — what the stages do for one kind of model (:attr:`LoadedModel.ops`): the lab's axes of stage 1
  (:func:`~biodyn.pipeline.read_id_inputs`), the kinematics of stage 2
  (:func:`~biodyn.pipeline.compute_id_kinematics`), the optimal method's plate weights and the residual check of
  stage 3 (:func:`~biodyn.pipeline.compute_id_dynamics`), the options it reads and its
  :class:`~biodyn.pipeline.PipelineConfig` (:func:`~biodyn.pipeline.id_config`); :class:`_BuiltinModelOps`
  (``18seg``), :class:`_OsimModelOps` (an ``.osim`` file), :class:`_PlanarModelOps` (``planar``, no 3D stages).
  The stages call these methods through the model they are given, so they import nothing from here.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import biodyn.io as _io
from biodyn.errors import BiodynWarning, ConfigError, InputFileError
from biodyn.kinematics.lab_frame import (
    detect_lab_up,
    lab_to_model_rotation,
    orient_reactions_upward,
    rotate_markers,
    rotate_wrenches,
)
from biodyn.models.segments18 import lengths_from_info
from biodyn.pipeline._config import ClinicalConfig, PipelineConfig, SubjectConfig
from biodyn.pipeline._id_dynamics import _engine_plate_covariance, _residual_against_weight
from biodyn.pipeline._id_kinematics import (
    _OSIM_FILTERS,
    IK_RMS_WARN_M,
    IdKinematics,
    _flag_unmeasured,
    _marker_kinematics,
    _model_foot_contact,
    _opensim_base,
    _opensim_kinematics,
    _opensim_marker_ik,
    choose_id_window,
)
from biodyn.pipeline._id_read import IdInputs, _in_window, _read_markers, analysis_window
from biodyn.pipeline._id_setup import _ID_OPTIONS, IdSetup, _common_config, _str, planar_id_config
from biodyn.pipeline._id_subject import (
    _CENTRE_BODY,
    _CENTRE_PREFIX,
    _check_builtin_engine,
    _check_subject,
    _choose_markerset,
    _marker_defined_lengths,
    _static_joint_centres,
    _with_centre_labels,
    _with_centre_markers,
    select_stillest_window,
    subject_from_trial,
)
from biodyn.timeseries import TimeSeries

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

__all__ = [
    "LoadedModel",
    "load_model",
    "reload_model",
]


@dataclass(frozen=True)
class LoadedModel:
    """A model ready for ID: the engine, its kind and (built-ins) the calibrated marker set."""

    engine: Any
    kind: str
    name: str
    markerset: Any = None
    info: dict = field(default_factory=dict)

    @property
    def ops(self) -> "_ModelOps":
        """What the ID stages do for this kind of model (:class:`_ModelOps`): the stages never ask for ``kind``."""
        try:
            return _MODEL_OPS[self.kind]
        except KeyError:
            raise ConfigError(f"LoadedModel kind {self.kind!r} has no ID stages; known kinds: "
                              f"{', '.join(_MODEL_OPS)} (build it with load_model)") from None


def load_model(model: str, /, *, engine: str | None = None, height_m: float | None = None,
               mass_kg: float | None = None, static=None, markerset: str = "auto",
               lab_rotation="auto", markers=None) -> LoadedModel:
    """The engine for ``model``: an ``.osim`` path (OpenSim engine) or ``"18seg"`` (Pinocchio).

    The ``18seg`` model is scaled from ``height_m`` and ``mass_kg`` (de Leva), except its thighs, shanks and hip
    width when the motion trial (else the static trial) is a ``.c3d`` with the Plug-in Gait lower-body markers and
    ``PROCESSING`` measurements: then they are the marker-defined joint centres' distances
    (:func:`~biodyn.models.marker_model.joint_centre_lengths`), with de Leva's thigh and shank inertia scaled to
    them; with such a static ``.c3d``, also the feet (``‖HEE−TOE‖`` − marker radius, de Leva's foot scaled to it)
    and the ankle heights (the ankle centres above the floor); ``info["segment_lengths"]`` says which, and why
    (absent for a non-C3D trial). The static calibration
    places the markers on that model; with such a model and a Plug-in Gait ``.c3d`` static, its static pose is
    fitted with the model's hip, knee and ankle centres held at the static's marker-defined ones (fixed virtual
    markers, not used by the IK), ``info["calibration_joint_centres"]`` giving the remaining distances [m].

    Parameters
    ----------
    model : str
        ``.osim`` file, or the built-in name ``18seg``.
    engine : {"pinocchio", "opensim"} or None, keyword-only
        Default None: inferred from ``model`` (``.osim`` → ``opensim``, a built-in name → ``pinocchio``).
    height_m, mass_kg : float, keyword-only
        Subject stature [m] and mass [kg] for a built-in model.
    static : path or TimeSeries, keyword-only
        Static trial (TRC/C3D) to calibrate the marker set on the built-in model (and, a Plug-in Gait C3D, the
        segment lengths when ``markers`` cannot give them).
    markerset : str, keyword-only
        Built-in marker set name or TOML path (``opensim_gait``, ``plug_in_gait``, ``plug_in_gait_lower``), or
        ``"auto"`` (default): the set whose segments the labels of ``markers`` (else of ``static``) determine
        (:func:`~biodyn.models.markersets.detect_markerset`); without either it is chosen when the markers come,
        in :func:`run_inverse_dynamics`.
    markers : path or TimeSeries, keyword-only
        The motion trial, for ``markerset="auto"`` and the marker-defined segment lengths (a ``.c3d`` path, or
        markers read from one: ``meta["source"]``).
    lab_rotation : (3, 3) array_like, "auto" or None, keyword-only
        Lab → model axes (:func:`lab_to_model_rotation`) applied to the static trial; ``"auto"`` (default): from
        the static's own markers (:func:`detect_lab_up`); None: none.
    """
    if engine is None:
        engine = "opensim" if str(model).endswith(".osim") else "pinocchio"
    if str(model).endswith(".osim"):
        if engine != "opensim":
            raise ConfigError(f"model {model} is an OpenSim model: use --engine opensim (Pinocchio cannot read .osim)")
        from biodyn.engines import OpenSimEngine

        if not Path(model).exists():
            raise InputFileError(model, "model file not found")
        return LoadedModel(OpenSimEngine(Path(model)), "osim", Path(model).stem, info={"file": str(model)})
    if model == "planar":
        raise ConfigError("load_model loads a 3D model ('18seg' or an .osim file); the planar chain of Cahouët et al. "
                          "runs as a whole: run_id(model='planar', ...) or `biodyn id --model planar`")
    if model != "18seg":
        raise ConfigError(f"unknown model {model!r}: give an .osim file or a built-in name ('18seg'; the planar "
                          "chain runs through run_id(model='planar', ...))")
    _check_builtin_engine(engine)
    height_m, mass_kg = _check_subject(height_m, mass_kg)
    from biodyn.engines import build_18seg

    lengths, lengths_info = _marker_defined_lengths(markers, static=False, mass_kg=mass_kg)
    if static is not None:  # the feet (and, without the motion trial's, the legs) from the standing trial
        st_lengths, static_info = _marker_defined_lengths(static, static=True, mass_kg=mass_kg)
        if lengths is None:
            lengths, lengths_info = st_lengths, static_info if static_info is not None else lengths_info
        elif st_lengths is not None and lengths_info is not None and static_info is not None:
            lengths = ({k: replace(v, foot_m=st_lengths[0][k].foot_m, ankle_height_m=st_lengths[0][k].ankle_height_m)
                        for k, v in lengths[0].items()}, lengths[1])
            lengths_info.update({k: static_info[k] for k in ("foot_m", "ankle_height_m") if k in static_info})
            st_name = Path(str(getattr(static, "meta", {}).get("source", static))).name
            lengths_info["why"] += f"; the feet from the static trial ({st_name}): " + (
                "foot = ‖HEE−TOE‖ − marker radius (Plug-in Gait's FootLength; de Leva's foot scaled to it), ankle "
                "height = the ankle centre above the floor")
    eng = build_18seg(height_m=float(height_m), mass_kg=float(mass_kg),
                      **({} if lengths is None else {"leg_lengths": lengths[0], "hip_width_m": lengths[1]}))
    info: dict[str, Any] = {"height_m": float(height_m), "mass_kg": float(mass_kg)}
    if lengths_info is not None:
        info["segment_lengths"] = lengths_info
    if markerset == "auto" and markers is None and static is None:
        return LoadedModel(eng, "18seg", "18seg", markerset=None, info=dict(info, markerset="auto"))
    ms, choice = _choose_markerset(markerset, markers if markers is not None else static)
    info["markerset"] = ms.name
    info["markerset_choice"] = choice
    if static is not None:
        from biodyn.models.calibration import calibrate_markerset

        st = _read_markers(static) if not isinstance(static, TimeSeries) else static
        if isinstance(lab_rotation, str) and lab_rotation == "auto":  # the model's up axis: against gravity
            lab_rotation = lab_to_model_rotation(detect_lab_up(markers=st),
                                                 model_up=-np.asarray(eng.gravity))
        if lab_rotation is not None and not np.allclose(lab_rotation, np.eye(3)):
            st = rotate_markers(st, lab_rotation)
        st = select_stillest_window(st)
        centres, why = (None, "") if lengths is None else _static_joint_centres(static, st, mass_kg=mass_kg)
        if centres is None:
            cal = calibrate_markerset(ms, eng, st, ignore_unknown=True)
            ms = cal.markerset
        else:  # the model's hip, knee and ankle centres held at the marker-defined ones in the static pose
            cal = calibrate_markerset(_with_centre_markers(ms), eng, _with_centre_labels(st, centres),
                                      ignore_unknown=True)
            ms = cal.markerset.subset([n for n in cal.markerset.names if not n.startswith(_CENTRE_PREFIX)])
            got = eng.point_positions(cal.q, [f"{b}_{s.lower()}" for s in "LR" for b in _CENTRE_BODY.values()],
                                      np.zeros((6, 3)))
            want = np.array([centres[f"{s}{j}"] for s in "LR" for j in _CENTRE_BODY])
            info["calibration_joint_centres"] = {
                "why": why, "distance_after_m": {f"{s}{j}": float(np.linalg.norm(g - w)) for (s, j), g, w in
                                                 zip([(s, j) for s in "LR" for j in _CENTRE_BODY], got, want)}}
        info.update(static=str(static), calibration_rms_before_m=cal.rms_before_m,
                    calibration_rms_after_m=cal.rms_after_m)
    else:
        ms = ms.for_height(float(height_m))
    return LoadedModel(eng, "18seg", "18seg", markerset=ms, info=info)


class _ModelOps:
    """What the 3D ID stages do for one kind of :class:`LoadedModel` (:attr:`LoadedModel.ops`).

    The stage functions (:func:`read_id_inputs`, :func:`compute_id_kinematics`, :func:`compute_id_dynamics`,
    :func:`run_id_setup`, :func:`reload_model`) call these methods instead of asking which model they have:
    :class:`_BuiltinModelOps` for the built-in ``18seg`` (Pinocchio, markers through
    :func:`biodyn.kinematics.ik.solve_ik`), :class:`_OsimModelOps` for an ``.osim`` file (OpenSim engine, OpenSim's
    own IK and ID processing), :class:`_PlanarModelOps` for ``planar`` (:func:`run_planar_id`, no 3D stages).
    """

    #: ``engine`` of results.json and id_arrays.npz.
    engine_name = ""
    #: The :class:`IdSetup` fields this kind reads; :meth:`check_setup` refuses any other set away from its default.
    reads: frozenset = frozenset()
    #: Why this kind does not read a field (the message of :meth:`check_setup`).
    unread_because: dict = {}
    #: The optimal method may add the q, v uncertainty propagated through the dynamics to its weights.
    propagates_kinematic_uncertainty = False

    def to_model_axes(self, lm: LoadedModel, markers, wrenches, /, *, lab_up):
        """``(markers, wrenches, R, negated)`` of stage 1 in the model's axes (R: lab → model, None: none)."""
        raise NotImplementedError(f"{type(self).__name__} has no stage 1 (to_model_axes): a 3D model kind defines it")

    def kinematics(self, inputs: IdInputs, /, *, filter_method: str, cutoff_hz: float, rate_hz, time_range,
                   window, marker_weights, prior_weight: float, joint_prior, smoothing: float, ik_setup, ik_output,
                   quiet: bool, angle_unit, couplers: str, speeds: str) -> IdKinematics:
        """Stage 2 (:func:`compute_id_kinematics`, whose keywords these are) on this kind of model."""
        raise NotImplementedError(f"{type(self).__name__} has no stage 2 (kinematics): a 3D model kind defines it")

    def optimal_covariances(self, engine, q, t, wrenches, sF, sM, /, *, lab):
        """``(base_covariance, plate_covariances, plate_loaded)`` of the optimal method's plate weights.

        ``sF`` (3,) [N], ``sM`` (3,) [N·m]: the plates' standard uncertainties; ``lab``: the lab's correlated terms
        (:func:`~biodyn.estimation.lab_uncertainty.compute_lab_terms_3d`) or None.
        """
        raise NotImplementedError(f"{type(self).__name__} has no optimal-method plate weights (optimal_covariances): "
                                  "a 3D model kind defines them")

    def check_residual(self, lm: LoadedModel, idr, info: dict, /) -> None:
        """Grade the pelvis residual of ``idr`` (records in ``info``); default: nothing to grade."""

    def ik_output(self, out, markers, /):
        """Where :func:`run_id` keeps the IK result of ``markers`` in ``out`` (None: not written)."""
        return None

    def check_setup(self, setup: "IdSetup", /) -> None:
        """Refuse an option of ``setup`` this kind does not read (it would be silently ignored), naming the fix."""
        default = IdSetup(model=setup.model, grf=None, out=Path("."))
        for name in _ID_OPTIONS:
            value = getattr(setup, name)
            if name in self.reads or value == getattr(default, name):
                continue
            why = self.unread_because.get(name, "it does not use it")
            given = _ID_OPTIONS[name] + ("" if isinstance(value, dict) else f" {value}")
            raise ConfigError(f"{given} is not read by --model {setup.model} ({why}): drop {_ID_OPTIONS[name]}")

    def config(self, setup: "IdSetup", /) -> PipelineConfig:
        """The :class:`~biodyn.pipeline.PipelineConfig` of ``setup`` (:func:`id_config`) for this kind."""
        raise ConfigError(f"--model {setup.model}: no pipeline set-up for this model kind")

    def run_id(self, setup: "IdSetup", /, *, quiet: bool) -> dict:
        """:func:`run_id_setup` for this kind: :func:`~biodyn.pipeline.run_pipeline` of :meth:`config`; the results.

        The 3D stages and ``biodyn id``'s files (``output.layout = "id"``).
        """
        from biodyn.pipeline._stages import run_pipeline  # the stages, not loaded by `biodyn id --help` or refusals

        return run_pipeline(self.config(setup), out=setup.out, quiet=quiet).results

    def rebuild(self, model: str, info: dict, /, *, source) -> LoadedModel:
        """The model of a ``biodyn id`` run, from ``id_arrays.npz``'s ``model`` and ``results.json``'s ``info``."""
        raise InputFileError(source, f"cannot rebuild model {model!r}: expected the built-in '18seg' or info.file = "
                                     "an .osim path")


class _BuiltinModelOps(_ModelOps):
    """A built-in model (``18seg``) on Pinocchio: lab vertical detected, marker IK and smoothing by biodyn."""

    engine_name = "pinocchio"
    propagates_kinematic_uncertainty = True
    reads = frozenset({"markers", "coordinates", "external_loads", "engine", "height_m", "mass_kg", "static",
                       "markerset", "filter_method", "cutoff_hz", "rate_hz", "grf_cutoff_hz", "smoothing",
                       "angle_unit", "clinical"})
    unread_because = {
        "ik_setup": "OpenSim's IK tool runs for an .osim model only; the built-in model's IK weights every marker "
                    "of its marker set",
        "couplers": "the built-in model has no coupled coordinates",
        "speeds": "the built-in model's speeds are the derivatives of the smoothed coordinates",
    }

    def to_model_axes(self, lm, markers, raw, /, *, lab_up):
        if markers is not None and not isinstance(markers, TimeSeries):
            markers = _read_markers(markers)
        if isinstance(lab_up, str) and lab_up == "auto":
            up = detect_lab_up(markers=markers, wrenches=raw)
        else:
            up = lab_to_model_rotation(lab_up).T @ np.array([0.0, 1.0, 0.0])
        raw, negated = orient_reactions_upward(raw, up)
        R = lab_to_model_rotation(up, model_up=-np.asarray(lm.engine.gravity))  # the model's up: against gravity
        if np.allclose(R, np.eye(3)):
            R = None
        else:
            raw = rotate_wrenches(raw, R)
            markers = rotate_markers(markers, R) if markers is not None else None
        return markers, raw, R, negated

    def kinematics(self, inputs: IdInputs, /, *, filter_method: str, cutoff_hz: float, rate_hz, time_range,
                   window, marker_weights, prior_weight: float, joint_prior, smoothing: float, ik_setup, ik_output,
                   quiet: bool, angle_unit, couplers: str, speeds: str) -> IdKinematics:
        lm, markers, coordinates, raw = inputs.model, inputs.markers, inputs.coordinates, inputs.wrenches
        eng, grf, R = lm.engine, inputs.grf, inputs.rotation
        ik = None
        if angle_unit is not None:
            raise ConfigError("--angle-unit is for an .osim model's coordinates file; the built-in models' "
                              "configurations (kinematics_q.sto) hold positions [m] and unit quaternions, no angles")
        if markers is None:
            from biodyn.kinematics.ik import propagate_smoothing_uncertainty, smooth_coordinates

            cq = _io.read_sto(coordinates, rotational=()).select(eng.configuration_labels)
            kin = smooth_coordinates(eng, cq, method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                                     smoothing=smoothing)
            t, q, v, a = kin.time, kin.q, kin.v, kin.a
            sig0 = np.full((cq.n_samples, eng.nv), np.deg2rad(1.0) / (2 * np.sqrt(3)))
            sig = propagate_smoothing_uncertainty(cq.time, sig0, method=filter_method, cutoff_hz=cutoff_hz,
                                                  rate_hz=rate_hz)
            win = analysis_window(cq.time, time_range, source=coordinates)
            filt = {"coordinates": kin.settings, "window_s": [float(win[0]), float(win[1])]}
            sel = _in_window(t, win)
            t, q, v, a, sig = t[sel], q[sel], v[sel], a[sel], tuple(s[sel] for s in sig)
            lm = replace(lm, info=dict(lm.info, **_model_foot_contact(eng, t, q, raw, grf=grf, R=R)))
        else:
            if window is None:
                inputs, window, time_range = choose_id_window(inputs, time_range=time_range)
                lm = inputs.model
            ms_report: dict = {}
            t, q, v, a, sig, filt, ik = _marker_kinematics(
                lm, markers, filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                time_range=time_range, weights=marker_weights, prior_weight=prior_weight, joint_prior=joint_prior,
                smoothing=smoothing, quiet=quiet, report=ms_report)
            lm = replace(lm, info=dict(lm.info, markerset_fit=ms_report, **_flag_unmeasured(window, t)))
            if not (ik.rms_m <= IK_RMS_WARN_M):
                import warnings

                warnings.warn(f"inverse kinematics: marker RMS error {ik.rms_m * 1000:.1f} mm (above "
                              f"{IK_RMS_WARN_M * 1000:.0f} mm): the marker set's positions do not fit this subject"
                              f"{'; give --static to calibrate them' if 'static' not in lm.info else ''}",
                              BiodynWarning, stacklevel=4)  # the caller of compute_id_kinematics
        base = None
        q_labels = eng.configuration_labels
        return IdKinematics(inputs=replace(inputs, model=lm, wrenches=tuple(raw)), time=t, q=q, v=v, a=a, sigma=sig,
                            filters=filt, ik=ik, q_labels=q_labels, base=base)

    def optimal_covariances(self, engine, q, t, wr, sF, sM, /, *, lab):
        from biodyn.estimation.optimal3d import plate_wrench_covariance

        covs = tuple(plate_wrench_covariance(force_sigma_N=sF, moment_sigma_Nm=sM, origin=w.point)
                     + (0.0 if lab is None else lab.plate_covariances[i]) for i, w in enumerate(wr))
        loaded = np.array([np.any(w.force != 0, axis=1) for w in wr]) if wr else None
        if lab is not None:  # the segment-mass term applies in every frame
            covs = covs + (lab.segment_covariance,)
            loaded = np.ones((1, t.size), bool) if loaded is None else np.vstack([loaded, np.ones(t.size, bool)])
        return None, covs, loaded

    def check_residual(self, lm, idr, info, /):
        if idr.residual_force_ground is not None:
            _residual_against_weight(idr, lm.info["mass_kg"] * float(np.linalg.norm(lm.engine.gravity)), info)

    def config(self, setup, /):
        s = setup
        if s.angle_unit is not None:
            raise ConfigError("--angle-unit is for an .osim model's coordinates file; the built-in models' "
                              "configurations (kinematics_q.sto) hold positions [m] and unit quaternions, no angles")
        _check_builtin_engine(s.engine)
        height_m, mass_kg = subject_from_trial(s.markers, s.grf, static=s.static, height_m=s.height_m,
                                               mass_kg=s.mass_kg)
        height_m, mass_kg = _check_subject(height_m, mass_kg)
        cl = s.clinical or {}
        flat = cl.get("flat_foot")
        return _common_config(
            s, kind="gait18", subject=SubjectConfig(height_m=float(height_m), mass_kg=float(mass_kg)),
            model={"static": _str(s.static), "markerset": s.markerset, "segment_lengths": "trial"},
            filters={"smoothing": float(s.smoothing), "rate_hz": 0.0 if s.rate_hz is None else float(s.rate_hz)},
            clinical=ClinicalConfig(conventions=cl.get("conventions", ""), moment_frame=cl.get("moment_frame", ""),
                                    inertia=cl.get("inertia", ""),
                                    flat_foot="auto" if flat is None else ("on" if flat else "off")))

    def rebuild(self, model, info, /, *, source):
        if "height_m" not in info or "mass_kg" not in info:
            raise InputFileError(source, "info lacks height_m/mass_kg needed to rebuild the 18-segment model")
        from biodyn.engines import build_18seg

        eng = build_18seg(height_m=float(info["height_m"]), mass_kg=float(info["mass_kg"]),
                          **lengths_from_info(info.get("segment_lengths")))  # the run's thighs/shanks
        return LoadedModel(eng, "18seg", "18seg", info=dict(info))


class _OsimModelOps(_ModelOps):
    """An ``.osim`` model on the OpenSim engine: data in OpenSim's ground, OpenSim's IK tool and ID processing."""

    engine_name = "opensim"
    reads = frozenset({"markers", "coordinates", "external_loads", "engine", "filter_method", "cutoff_hz",
                       "grf_cutoff_hz", "ik_setup", "angle_unit", "couplers", "speeds"})
    unread_because = {
        "height_m": "an .osim model is used as scaled (scale it in OpenSim first)",
        "mass_kg": "an .osim model is used as scaled (scale it in OpenSim first)",
        "static": "an .osim model's markers are its own (place them with OpenSim's Scale tool)",
        "markerset": "an .osim model's markers are its own MarkerSet",
        "rate_hz": "OpenSim's ID processing keeps the coordinates' own instants",
        "smoothing": "it is the bspline filter's, and an .osim model is filtered by OpenSim's ID processing",
        "clinical": "the Plug-in Gait outputs are the built-in 18seg model's",
    }

    def to_model_axes(self, lm, markers, raw, /, *, lab_up):
        return markers, raw, None, False  # OpenSim data are taken in the model's ground

    def kinematics(self, inputs: IdInputs, /, *, filter_method: str, cutoff_hz: float, rate_hz, time_range,
                   window, marker_weights, prior_weight: float, joint_prior, smoothing: float, ik_setup, ik_output,
                   quiet: bool, angle_unit, couplers: str, speeds: str) -> IdKinematics:
        lm, markers, coordinates, raw = inputs.model, inputs.markers, inputs.coordinates, inputs.wrenches
        eng = lm.engine
        ik = None
        osim_ik = None
        if markers is not None:
            osim_ik = _opensim_marker_ik(lm, markers, ik_output=ik_output, ik_setup=ik_setup, wrenches=raw)
            coordinates = osim_ik.motion_file
            if not np.allclose(osim_ik.lab_to_ground, np.eye(3)):  # the plates of the same lab, same rotation
                raw = rotate_wrenches(raw, osim_ik.lab_to_ground)
        if filter_method not in _OSIM_FILTERS:
            raise ConfigError(f"--filter {filter_method} is not available for an .osim model: use "
                              f"{' or '.join(_OSIM_FILTERS)} (OpenSim's ID processing: its 3rd-order IIR low-pass at "
                              "--cutoff, or no filter)")
        t, q, v, a, sig, filt = _opensim_kinematics(eng, coordinates, time_range=time_range, angle_unit=angle_unit,
                                                    cutoff_hz=cutoff_hz if filter_method == "butterworth" else None,
                                                    couplers=couplers, speeds=speeds)
        if osim_ik is not None:
            filt["ik"] = dict(osim_ik.settings, markers=list(osim_ik.markers), missing=list(osim_ik.missing),
                              output=str(osim_ik.motion_file))
        base = _opensim_base(eng)
        q_labels = tuple(eng.coordinate_names)
        return IdKinematics(inputs=replace(inputs, model=lm, wrenches=tuple(raw)), time=t, q=q, v=v, a=a, sigma=sig,
                            filters=filt, ik=ik, q_labels=q_labels, base=base)

    def optimal_covariances(self, engine, q, t, wr, sF, sM, /, *, lab):
        return _engine_plate_covariance(engine, q, wr, sF, sM, lab=lab), (), None

    def config(self, setup, /):
        s = setup
        return _common_config(
            s, kind="osim", subject=SubjectConfig(),
            model={"file": str(s.model), "ik_setup": _str(s.ik_setup)},
            trial={"angle_unit": "auto" if s.angle_unit is None else s.angle_unit, "couplers": s.couplers,
                   "speeds": s.speeds}, filters={}, clinical=ClinicalConfig())

    def check_residual(self, lm, idr, info, /):
        # the residual is the base coordinates' generalized force (OpenSim's pelvis_tx/ty/tz forces in ground)
        if idr.residual_generalized.shape[1:] == (6,) and idr.residual_generalized.shape[0]:
            _residual_against_weight(idr, lm.engine.total_mass * float(np.linalg.norm(lm.engine.gravity)), info)

    def ik_output(self, out, markers, /):
        return Path(out) / "ik.mot" if markers is not None else None

    def rebuild(self, model, info, /, *, source):
        if not str(info.get("file", "")).endswith(".osim"):
            return super().rebuild(model, info, source=source)
        return load_model(str(info["file"]), engine="opensim")


class _PlanarModelOps(_ModelOps):
    """``--model planar``: the sagittal chain of the planar back end (:func:`run_planar_id`), no 3D stages."""

    engine_name = "planar"
    reads = frozenset({"markers", "height_m", "mass_kg"})
    unread_because = {
        "coordinates": "the planar chain's angles come from its ankle, hip, shoulder and wrist markers (--markers)",
        "filter_method": "the planar back end low-passes markers at 6 Hz and forces at 9 Hz (Cahouët et al.)",
        "cutoff_hz": "the planar back end low-passes markers at 6 Hz and forces at 9 Hz (Cahouët et al.)",
        "grf_cutoff_hz": "the planar back end low-passes the forces at 9 Hz (Cahouët et al.)",
        "rate_hz": "the planar chain is analysed at the markers' rate",
        "smoothing": "the planar back end low-passes markers at 6 Hz (Cahouët et al.)",
        "external_loads": "the planar chain stands with its feet on the plate, whose wrench the --grf file gives",
        "engine": "the planar chain is built in",
        "static": "the planar chain is scaled from --height and --mass",
        "markerset": "the planar chain reads the ankle, hip, shoulder and wrist markers",
        "ik_setup": "OpenSim's IK tool runs for an .osim model only",
        "angle_unit": "it is the unit of an .osim model's coordinates file",
        "couplers": "the planar chain has no coupled coordinates",
        "speeds": "the planar chain's speeds are centred differences of its angles",
        "clinical": "the Plug-in Gait outputs are the built-in 18seg model's",
    }

    def config(self, setup, /):
        s = setup
        return planar_id_config(grf=s.grf, method=s.method, markers=s.markers, height_m=s.height_m,
                                mass_kg=s.mass_kg, time_range=s.time_range, uncertainty=s.uncertainty)


#: :attr:`LoadedModel.kind` -> what the stages do for it.
_MODEL_OPS: dict[str, _ModelOps] = {"18seg": _BuiltinModelOps(), "osim": _OsimModelOps()}
#: ``--model planar`` (:func:`run_id` only: no :class:`LoadedModel` of this kind).
_PLANAR_OPS = _PlanarModelOps()


def _model_ops_for(model: str, /) -> _ModelOps:
    """What the stages do for the model a ``--model`` value names: an ``.osim`` file, ``18seg`` or ``planar``."""
    ops = _MODEL_OPS["osim"] if str(model).endswith(".osim") else (
        _PLANAR_OPS if str(model) == "planar" else _MODEL_OPS.get(str(model)))
    if ops is None:
        raise ConfigError(f"unknown model {model!r}: give an .osim file or a built-in name ('18seg', 'planar')")
    return ops


def reload_model(model: str, info: dict, /, *, source="results.json") -> LoadedModel:
    """The model of a ``biodyn id`` run, rebuilt as the run built it.

    Parameters
    ----------
    model : str
        ``id_arrays.npz``'s ``model``: ``18seg``, or the ``.osim`` file's stem.
    info : dict
        ``results.json``'s ``info``: the built-in model's ``height_m`` [m], ``mass_kg`` [kg] and
        ``segment_lengths``; an ``.osim`` model's ``file``.
    source : path or str, keyword-only
        The file ``info`` comes from, for the messages.

    Returns
    -------
    LoadedModel
        Without a marker set (tracking and contact fits need the engine only).

    Raises
    ------
    InputFileError
        ``info`` lacks what the model needs (naming it), or the run's model cannot be rebuilt (``planar``).
    """
    kind = "osim" if str(info.get("file", "")).endswith(".osim") else model
    ops = _MODEL_OPS.get(kind, _ModelOps())
    return ops.rebuild(model, info, source=source)
