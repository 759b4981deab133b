"""``biodyn id`` stage 3: joint moments and pelvis residuals by one method, as an :class:`IdRun`.

:func:`compute_id_dynamics` — :func:`~biodyn.dynamics.inverse3d.compute_inverse_dynamics_3d` (``top-down``,
``bottom-up``, ``corrected`` = seed 1's double-support correction then bottom-up) or
:func:`~biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d` (``optimal``, ISO-GUM weights: the plates'
covariances of the model's kind, :func:`_engine_plate_covariance` through an engine's base rows);
:func:`run_inverse_dynamics` runs stages 1–3 in a row (the ``gait18`` and ``osim`` back ends of ``biodyn run`` call
the same three).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from biodyn._stats import median
from biodyn.errors import BiodynWarning, ConfigError
from biodyn.estimation.lab_uncertainty import LabUncertainty, check_uncertainty, compute_lab_terms_3d
from biodyn.pipeline._id_kinematics import IdKinematics, compute_id_kinematics
from biodyn.pipeline._id_read import read_id_inputs, resample_wrenches, wrenches_to_plates
from biodyn.results import Result

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

if TYPE_CHECKING:  # the model kinds (biodyn.pipeline._id_models) build on these stages
    from biodyn.pipeline._id_models import LoadedModel

__all__ = [
    "IdRun",
    "compute_id_dynamics",
    "run_inverse_dynamics",
    "DEFAULT_FORCE_RESOLUTION_N",
    "DEFAULT_MOMENT_RESOLUTION_NM",
]


#: Plate resolutions of Cahouët et al. (2002) §2.3.1 (AMTI): 1 N horizontal, 3 N vertical, 3 N·m.
DEFAULT_FORCE_RESOLUTION_N = (1.0, 3.0, 1.0)
DEFAULT_MOMENT_RESOLUTION_NM = 3.0
_METHODS = ("top-down", "bottom-up", "optimal", "corrected")


@dataclass(frozen=True)
class IdRun(Result):
    """Everything one ``biodyn id`` run computed (its files: :mod:`biodyn.pipeline._id_write`)."""

    method: str = ""
    engine: str = ""
    model: str = ""
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a_measured: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    q_labels: tuple = ()
    coordinate_names: tuple = ()
    force_labels: tuple = ()
    inverse_dynamics: Any = None
    optimal: Any = None
    ik: Any = None
    wrenches: tuple = ()
    filters: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """``residual_rms`` / ``residual_peak`` {"force_N", "moment_Nm"} and the run description."""
        fn, mn = self.inverse_dynamics.residual_norms()
        return {"method": self.method, "engine": self.engine, "model": self.model, "filters": self.filters,
                "n_frames": int(self.time.size), "time_range_s": [float(self.time[0]), float(self.time[-1])],
                "residual_rms": {"force_N": float(np.sqrt(np.mean(fn**2))),
                                 "moment_Nm": float(np.sqrt(np.mean(mn**2)))},
                "residual_peak": {"force_N": float(fn.max()), "moment_Nm": float(mn.max())},
                "info": self.info}


def _force_labels(engine, names):
    labels = getattr(engine, "generalized_force_labels", None)
    if labels:
        return tuple(labels)
    return tuple(n + ("_force" if n.split("_")[-1] in ("tx", "ty", "tz") else "_moment") for n in names)


#: Pelvis residual force RMS, as a fraction of body weight, above which ``biodyn id`` warns.
RESIDUAL_WARN_BODY_WEIGHT = 0.5


def _residual_against_weight(idr, weight_n: float, info: dict) -> None:
    """Record the residual force RMS / body weight in ``info``; warn above :data:`RESIDUAL_WARN_BODY_WEIGHT`."""
    fn, _ = idr.residual_norms()
    ratio = float(np.sqrt(np.mean(fn**2)) / weight_n)
    info["body_weight_N"] = weight_n
    info["residual_rms_force_per_body_weight"] = ratio
    if ratio > RESIDUAL_WARN_BODY_WEIGHT:
        import warnings

        warnings.warn(f"the pelvis residual force is {ratio:.2f} body weight (RMS): a load the plates did not measure, "
                      "or kinematics that do not fit the trial; see info.contact and ik in results.json",
                      BiodynWarning, stacklevel=3)


def grf_filter_record(cutoff_hz, /) -> dict:
    """How the ground reactions were brought onto the kinematic instants (results.json ``filters.grf``).

    Parameters
    ----------
    cutoff_hz : float or None
        Low-pass cut-off of the plates [Hz] (None: none).

    Returns
    -------
    dict
    """
    return {"resampling": "natural cubic spline at the kinematic times", "cutoff_hz": cutoff_hz}


def compute_id_dynamics(kin: IdKinematics, /, *, method: str, wrenches=None, grf_cutoff_hz: float | None = None,
                        force_resolution_N=DEFAULT_FORCE_RESOLUTION_N,
                        moment_resolution_Nm=DEFAULT_MOMENT_RESOLUTION_NM, plate_override=None,
                        propagate_kinematic_uncertainty: bool = True, uncertainty: str = "lab") -> IdRun:
    """Stage 3: joint moments and pelvis residuals by one method on the kinematics of stage 2.

    Parameters
    ----------
    kin : IdKinematics
        From :func:`compute_id_kinematics`.
    method : {"top-down", "bottom-up", "optimal", "corrected"}, keyword-only
        :func:`~biodyn.dynamics.inverse3d.compute_inverse_dynamics_3d` (top-down: no plate applied) or
        :func:`~biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d` (optimal, ISO-GUM weights).
    wrenches : sequence of biodyn.trial.Wrench or None, keyword-only
        The ground reactions at ``kin.time`` (model axes); None: ``kin.inputs.wrenches`` resampled there
        (:func:`resample_wrenches`, natural cubic spline after a ``grf_cutoff_hz`` low-pass).
    grf_cutoff_hz : float or None, keyword-only
        Low-pass cut-off of the ground reactions [Hz] (None: none).
    force_resolution_N : (3,) sequence of float, keyword-only
        Plate force resolution E [N] (σ = E/(2√3)), for the optimal method's weights.
    moment_resolution_Nm : float, keyword-only
        Plate moment resolution E [N·m].
    plate_override : dict or None, keyword-only
        Plate → foot assignment replacing the automatic one (:func:`~biodyn.dynamics.inverse3d.assign_plates_to_feet`).
    propagate_kinematic_uncertainty : bool, keyword-only
        Optimal method on a built-in model: weights include the q, v uncertainty propagated through the dynamics.
    uncertainty : {"lab", "sensor"}, keyword-only
        Optimal method's weights: ISO-GUM sensor resolution only (``sensor``), or with the lab's correlated errors
        added (``lab``, default: soft-tissue artefact, joint-centre, segment-mass and plate-calibration errors,
        :mod:`biodyn.estimation.lab_uncertainty`).

    Returns
    -------
    IdRun
    """
    from biodyn.dynamics.inverse3d import assign_plates_to_feet, compute_inverse_dynamics_3d
    from biodyn.estimation.optimal3d import estimate_optimal_accelerations_3d, standard_uncertainty_from_resolution

    if method not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}, found {method!r}")
    check_uncertainty(uncertainty)
    inputs = kin.inputs
    lm, grf, R = inputs.model, inputs.grf, inputs.rotation
    eng = lm.engine
    t, q, v, a, sig, ik = kin.time, kin.q, kin.v, kin.a, kin.sigma, kin.ik
    filt = dict(kin.filters)
    wr = (resample_wrenches(inputs.wrenches, t, cutoff_hz=grf_cutoff_hz, source=grf) if wrenches is None
          else tuple(wrenches))
    if any(np.shape(w.force)[0] != t.size for w in wr):
        raise ConfigError(f"the ground reactions have {[np.shape(w.force)[0] for w in wr]} samples; the kinematics "
                          f"{t.size}: resample them at the kinematic instants (resample_wrenches)")
    filt["grf"] = grf_filter_record(grf_cutoff_hz)
    body_names = set(eng.body_names)
    if not all(w.applied_to in body_names for w in wr) or plate_override:
        plates = wrenches_to_plates(wr)
        wr = assign_plates_to_feet(eng, q, plates, override=plate_override)
        assignment = ("automatic from COP and foot positions"
                      + (f", override {plate_override}" if plate_override else ""))
    else:
        assignment = "ExternalLoads applied_to"
    info = dict(lm.info, plate_assignment=assignment, wrenches=[w.name for w in wr],
                lab_to_model_rotation=None if R is None else np.round(R, 12).tolist(), grf_negated=inputs.negated)
    a_meas = a
    opt = None
    if method == "optimal":
        sig_q, sig_v, sig_a = sig
        sF = standard_uncertainty_from_resolution(np.asarray(force_resolution_N, float))
        sM = standard_uncertainty_from_resolution(np.broadcast_to(moment_resolution_Nm, 3).astype(float))
        kinematic = propagate_kinematic_uncertainty and lm.ops.propagates_kinematic_uncertainty
        lab = compute_lab_terms_3d(eng, t, q, v, a, wr) if uncertainty == "lab" else None
        if lab is not None:  # correlated lab errors beside the sensor resolution (independent: variances add)
            sig_q, sig_v, sig_a = (np.sqrt(s**2 + x**2) for s, x in zip(sig, (lab.sigma_q, lab.sigma_v, lab.sigma_a)))
        cov, covs, loaded = lm.ops.optimal_covariances(eng, q, t, wr, sF, sM, lab=lab)
        opt = estimate_optimal_accelerations_3d(
            eng, q, v, a, wrenches=wr, sigma_a=sig_a, base_covariance=cov, plate_covariances=covs,
            plate_loaded=loaded, sigma_q=sig_q if kinematic else None, sigma_v=sig_v if kinematic else None,
            time=t, base=kin.base)
        idr = opt.inverse_dynamics
        assert idr is not None  # estimate_optimal_accelerations_3d always runs the inverse dynamics
        a = opt.a_optimal
        filt["weights"] = {"plates": f"ISO-GUM E/(2√3), force {list(force_resolution_N)} N, moment "
                                     f"{moment_resolution_Nm} N·m", "coordinates": "IK residual covariance"
                           if ik is not None else "1° resolution", "kinematic_propagation": kinematic,
                           "uncertainty": uncertainty}
        if lab is not None:
            filt["weights"]["lab"] = {"model": asdict(LabUncertainty()), "sigma_a_lab_median": float(
                median(lab.sigma_a)), "sigma_a_sensor_median": float(median(sig[2]))}
    else:
        idr = compute_inverse_dynamics_3d(eng, q, v, a, wrenches=wr if method != "top-down" else (),
                                          method=method, time=t, base=kin.base)
    lm.ops.check_residual(lm, idr, info)
    names = tuple(eng.coordinate_names)
    return IdRun(success=True, message=f"{method} ID over {t.size} frames", method=method,
                 engine=lm.ops.engine_name, model=lm.name, time=t, q=q, v=v, a=a,
                 a_measured=a_meas, q_labels=kin.q_labels, coordinate_names=names,
                 force_labels=_force_labels(eng, names), inverse_dynamics=idr, optimal=opt, ik=ik, wrenches=tuple(wr),
                 filters=filt, info=info)


def run_inverse_dynamics(lm: LoadedModel, /, *, grf, method: str, markers=None, coordinates=None,
                         external_loads=None, filter_method: str = "butterworth", cutoff_hz: float = 6.0,
                         rate_hz: float | None = None, time_range=None, grf_cutoff_hz: float | None = None,
                         force_resolution_N=DEFAULT_FORCE_RESOLUTION_N,
                         moment_resolution_Nm=DEFAULT_MOMENT_RESOLUTION_NM, marker_weights=None,
                         prior_weight: float = 1e-4, joint_prior=None, plate_override=None,
                         propagate_kinematic_uncertainty: bool = True, lab_up="auto", uncertainty: str = "lab",
                         smoothing: float = 0.0, ik_setup=None, ik_output=None, quiet: bool = True,
                         angle_unit: str | None = None, couplers: str = "model", speeds: str = "spline") -> IdRun:
    """The three 3D stages in a row.

    :func:`read_id_inputs` → :func:`compute_id_kinematics` → :func:`compute_id_dynamics` — on a loaded model; returns an
    :class:`IdRun` (nothing written but, for an ``.osim`` model with ``markers``, OpenSim's IK result ``ik_output``).

    The keywords are those of the three stages. An ``.osim`` model with ``markers``: OpenSim's own
    InverseKinematicsTool (:mod:`biodyn.kinematics.opensim_ik`; task weights from ``ik_setup`` when given) writes
    ``ik_output`` (``.mot``, degrees; default a temporary file), which then goes through OpenSim's ID processing like
    a ``--coordinates`` file; markers and plates of a lab whose vertical is not y are turned into OpenSim's ground by
    the same rotation. Markers on the built-in model: the marker set is chosen from the labels when ``lm`` has none
    (``markerset="auto"``), and markers that do not fix every segment the set tracks are refused
    (:class:`~biodyn.errors.UnknownMarkerError`). Without ``time_range`` the window is the longest run of frames,
    within the C3D's events, where every foot is in swing or on a live plate (:mod:`biodyn.dynamics.plate_contact`);
    with it, frames with a foot on the ground on no plate are flagged (warning, ``info["contact"]``).

    Parameters
    ----------
    lm : LoadedModel
        From :func:`load_model`.
    grf, markers, coordinates, external_loads, lab_up : keyword-only
        Stage 1, :func:`read_id_inputs`.
    method : {"top-down", "bottom-up", "optimal", "corrected"}, keyword-only
        Stage 3, :func:`compute_id_dynamics`.
    filter_method, cutoff_hz, rate_hz, time_range, smoothing : keyword-only
        Stage 2, :func:`compute_id_kinematics`.
    marker_weights, prior_weight, joint_prior, ik_setup, ik_output, quiet : keyword-only
        Stage 2, :func:`compute_id_kinematics`.
    angle_unit, couplers, speeds : keyword-only
        Stage 2, :func:`compute_id_kinematics`.
    grf_cutoff_hz, force_resolution_N, moment_resolution_Nm, plate_override : keyword-only
        Stage 3, :func:`compute_id_dynamics`.
    propagate_kinematic_uncertainty, uncertainty : keyword-only
        Stage 3, :func:`compute_id_dynamics`.

    Returns
    -------
    IdRun
    """
    if method not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}, found {method!r}")
    inputs = read_id_inputs(lm, grf=grf, markers=markers, coordinates=coordinates, external_loads=external_loads,
                            lab_up=lab_up)
    kin = compute_id_kinematics(inputs, filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                                time_range=time_range, marker_weights=marker_weights, prior_weight=prior_weight,
                                joint_prior=joint_prior, smoothing=smoothing, ik_setup=ik_setup, ik_output=ik_output,
                                quiet=quiet, angle_unit=angle_unit, couplers=couplers, speeds=speeds)
    return compute_id_dynamics(kin, method=method, grf_cutoff_hz=grf_cutoff_hz, force_resolution_N=force_resolution_N,
                               moment_resolution_Nm=moment_resolution_Nm, plate_override=plate_override,
                               propagate_kinematic_uncertainty=propagate_kinematic_uncertainty,
                               uncertainty=uncertainty)


def _engine_plate_covariance(engine, q, wrenches, sF, sM, *, lab=None):
    """Σ_b through an engine's base rows: G (6×6 per frame) from unit wrenches on the base body.

    ``lab`` (:class:`~biodyn.estimation.lab_uncertainty.LabTerms3D`): its plate-calibration and segment-mass
    covariances at the ground origin are added through the same G.
    """
    from biodyn.estimation.optimal3d import plate_wrench_covariance

    n = q.shape[0]
    base_body = next((b for b in ("pelvis",) if b in engine.body_names), engine.body_names[0])
    G = np.zeros((n, 6, 6))
    for i in range(6):
        e = np.zeros((n, 6))
        e[:, i] = 1.0
        G[:, :, i] = engine.generalized_loads_batch(q, [(base_body, e)])[:, engine.base_indices]
    cov = np.zeros((n, 6, 6))
    extra: list = []
    for w in wrenches:
        loaded = np.any(w.force != 0, axis=1)[:, None, None]
        S = plate_wrench_covariance(force_sigma_N=sF, moment_sigma_Nm=sM, origin=w.point)
        if lab is not None:
            S = S + lab.plate_covariances[len(extra)]
        extra.append(S)
        cov += loaded * np.einsum("nij,njk,nlk->nil", G, S, G)
    if lab is not None:
        cov += np.einsum("nij,njk,nlk->nil", G, lab.segment_covariance, G)
    return cov
