"""``biodyn id``: a gait-lab trial → joint moments and pelvis residuals, by top-down, bottom-up or optimal ID.

:func:`run_id` = :func:`run_id_setup` of :func:`~biodyn.pipeline._id_setup.id_setup`: the options resolved into an
:class:`~biodyn.pipeline.IdSetup`, then :func:`~biodyn.pipeline.run_pipeline` on :func:`id_config` of it
(``output.layout = "id"``), each step done by the model's kind (:func:`~biodyn.pipeline._id_models._model_ops_for`).
The stages, each a function so that scripts can run any prefix, live in modules named after them:

1. ``_id_models`` — :func:`~biodyn.pipeline.load_model`: an ``.osim`` file (OpenSim engine) or the built-in
   ``18seg`` (Pinocchio; scaled from height and mass, marker set calibrated from a static trial when one is given;
   the subject from the trial's files, ``_id_subject``), and what each kind of model does at each stage.
2. ``_id_read`` — :func:`~biodyn.pipeline.read_id_inputs`: the ground reactions
   (:func:`~biodyn.pipeline.read_ground_reactions`: ``.mot`` GRF with an ExternalLoads XML (OpenSim), a ``.mot``
   with OpenSim's ``ground_force_v/p`` / ``ground_torque_`` columns, or a C3D's force platforms; labelled wrenches
   at the COP in ground) and the markers, turned into the model's axes (y up).
3. ``_id_kinematics`` — :func:`~biodyn.pipeline.compute_id_kinematics`: from markers (IK,
   :func:`biodyn.kinematics.ik.solve_ik`, then :func:`~biodyn.kinematics.ik.smooth_coordinates`, in the window of
   :func:`~biodyn.pipeline.choose_id_window`) or from a coordinates file (OpenSim: the ID tool's own processing,
   :func:`~biodyn.signal.opensim_processing.process_coordinates_like_opensim_id`).
4. ``_id_dynamics`` — :func:`~biodyn.pipeline.compute_id_dynamics`: the method,
   :func:`~biodyn.dynamics.inverse3d.compute_inverse_dynamics_3d` (``top-down``, ``bottom-up``, ``corrected`` =
   seed 1's double-support correction then bottom-up; Pinocchio models) or
   :func:`~biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d` (``optimal``, ISO-GUM weights).
   :func:`~biodyn.pipeline.run_inverse_dynamics` runs stages 2–4; the ``gait18`` back end of ``biodyn run`` calls
   the same three.
5. ``_id_write`` — :func:`~biodyn.pipeline.write_id_outputs`: ``inverse_dynamics.sto``, ``kinematics_*.sto``,
   ``results.json`` and ``id_arrays.npz`` in ``DIR`` (described there).

``_id_setup`` holds :class:`~biodyn.pipeline.IdSetup` and the set-up pieces the model kinds build their
:class:`~biodyn.pipeline.PipelineConfig` from. Imports go one way: ``_id_read`` → ``_id_subject`` →
``_id_kinematics`` → ``_id_dynamics`` → ``_id_write``; ``_id_setup``; ``_id_models`` (each kind's part in every
stage, which the stages reach through the model they are given, ``lm.ops``, never by importing it); this module.
"""
from __future__ import annotations

from biodyn.pipeline._config import PipelineConfig
from biodyn.pipeline._id_models import _model_ops_for
from biodyn.pipeline._id_read import _reading_each_file_once
from biodyn.pipeline._id_setup import IdSetup, id_setup, planar_id_config

__all__ = [
    "run_id",
    "id_config",
    "run_id_setup",
    "run_planar_id",
]


def run_id(*, model: str | None = None, grf=None, method: str = "bottom-up", out=None, markers=None,
           coordinates=None, external_loads=None, engine: str | None = None, height_m: float | None = None,
           mass_kg: float | None = None, static=None, markerset: str = "auto",
           filter_method: str | None = "butterworth", cutoff_hz: float | None = 6.0, rate_hz: float | None = None,
           time_range=None, grf_cutoff_hz: float | None = None, smoothing: float = 0.0, quiet: bool = False,
           setup=None, angle_unit: str | None = None, couplers: str = "model", speeds: str = "spline",
           ik_setup=None, uncertainty: str = "lab", clinical: dict | None = None) -> dict:
    """The ``biodyn id`` command: load, compute, write; returns the results dict.

    A built-in model without ``height_m``/``mass_kg`` takes them from the C3D's subject parameters (the markers',
    else the GRF's); without ``height_m`` but with a static trial, the stature is estimated from it
    (:func:`estimate_height_from_static`). Without ``grf`` (and no ``setup``), a ``.c3d`` ``markers`` file supplies
    the ground reactions (its force plates). ``engine`` None: inferred from the model (:func:`load_model`).
    ``filter_method`` / ``cutoff_hz`` None: ``butterworth`` at 6 Hz, or what ``setup`` says. ``ik_setup``: an
    OpenSim IK set-up for an ``.osim`` model with ``markers`` (OpenSim's IK result is written as ``out/ik.mot``).

    ``setup``: an OpenSim InverseDynamicsTool setup (:func:`biodyn.io.opensim_setup.read_id_setup`) run as
    written — ``model_file``, ``coordinates_file``, ``external_loads_file`` (its ``datafile`` is the GRF),
    ``lowpass_cutoff_frequency_for_coordinates`` (−1: ``--filter none``), ``time_range``, ``results_directory``
    and ``output_gen_force_file``; every argument given here overrides the setup's value.

    Parameters
    ----------
    model : str, keyword-only
        An ``.osim`` file, ``18seg`` or ``planar`` (``--model``).
    grf : path, keyword-only
        Ground reactions (``--grf``; default: the plates of a ``.c3d`` ``markers``).
    method : {"top-down", "bottom-up", "optimal", "corrected"}, keyword-only
        Inverse-dynamics method (:func:`compute_id_dynamics`).
    out : path, keyword-only
        Output directory (created).
    markers, coordinates : path, keyword-only
        The kinematics: a marker trial or a coordinates file (exactly one).
    external_loads : path, keyword-only
        OpenSim ExternalLoads XML (the bodies the ``grf`` columns act on).
    engine : {"pinocchio", "opensim"} or None, keyword-only
        Default: inferred from the model.
    height_m, mass_kg : float, keyword-only
        Subject stature [m] and mass [kg] for a built-in model.
    static : path, keyword-only
        Static trial calibrating the marker set of the built-in model.
    markerset : str, keyword-only
        Built-in marker set, TOML file or ``"auto"``.
    filter_method, cutoff_hz, rate_hz, smoothing : keyword-only
        Coordinate processing (:func:`compute_id_kinematics`).
    time_range : (2,) sequence of float or None, keyword-only
        Analysis window [s] (``--t0``, ``--t1``).
    grf_cutoff_hz : float or None, keyword-only
        Low-pass cut-off of the ground reactions [Hz].
    quiet : bool, keyword-only
        No progress output and no summary lines.
    setup : path, keyword-only
        An OpenSim InverseDynamicsTool setup (see above).
    angle_unit, couplers, speeds : keyword-only
        An ``.osim`` model's coordinates file (:func:`compute_id_kinematics`).
    ik_setup : path, keyword-only
        OpenSim IK set-up for an ``.osim`` model with ``markers``.
    uncertainty : {"lab", "sensor"}, keyword-only
        ``--uncertainty``: the optimal method's weights (:func:`compute_id_dynamics`).
    clinical : dict, keyword-only, optional
        Options of the Plug-in Gait outputs (``18seg`` with a ``.c3d`` ``markers``):
        :func:`biodyn.pipeline._clinical.clinical_options`.

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    return run_id_setup(id_setup(model=model, grf=grf, method=method, out=out, markers=markers,
                                 coordinates=coordinates, external_loads=external_loads, engine=engine,
                                 height_m=height_m, mass_kg=mass_kg, static=static, markerset=markerset,
                                 filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                                 time_range=time_range, grf_cutoff_hz=grf_cutoff_hz, smoothing=smoothing, setup=setup,
                                 angle_unit=angle_unit, couplers=couplers, speeds=speeds, ik_setup=ik_setup,
                                 uncertainty=uncertainty, clinical=clinical), quiet=quiet)


def id_config(setup: IdSetup, /) -> PipelineConfig:
    """The :class:`~biodyn.pipeline.PipelineConfig` that runs ``setup`` (``biodyn id``) through the pipeline.

    :func:`~biodyn.pipeline.run_pipeline` with ``output.layout = "id"``, tracking and report off.

    The options map onto set-up keys as follows (options at their default leave the key at its own): ``--model``
    → ``model.kind`` (``gait18`` for ``18seg``, ``osim`` and ``model.file`` for an ``.osim``), ``--grf`` →
    ``trial.forces``, ``--markers`` / ``--coordinates`` / ``--external-loads`` → ``trial.markers`` /
    ``trial.coordinates`` / ``trial.external_loads``, ``--method`` → ``inverse_dynamics.methods`` (one),
    ``--engine`` → ``model.engine``, ``--height`` / ``--mass`` → ``subject.height_m`` / ``mass_kg`` (a built-in
    model: those not given read from the trial, :func:`subject_from_trial`), ``--static`` / ``--markerset`` →
    ``model.static`` / ``model.markerset`` (and ``model.segment_lengths = "trial"``), ``--filter`` / ``--cutoff``
    / ``--smoothing`` / ``--rate`` → ``filter.coordinate_filter`` / ``marker_cutoff_hz`` / ``smoothing`` /
    ``rate_hz`` (0: none), ``--grf-cutoff`` → ``filter.force_cutoff_hz`` (not given: ``filter.force_filter =
    "none"``), ``--t0`` / ``--t1`` → ``trial.time_start_s`` / ``time_end_s``, ``--ik-setup`` → ``model.ik_setup``,
    ``--angle-unit`` / ``--couplers`` / ``--speeds`` → ``trial.angle_unit`` / ``couplers`` / ``speeds``,
    ``--uncertainty`` → ``inverse_dynamics.uncertainty``, the Plug-in Gait options → ``[clinical]``, an OpenSim
    setup's ``output_gen_force_file`` → ``output.gen_force_file`` (and its record → ``provenance``).

    Parameters
    ----------
    setup : IdSetup
        From :func:`id_setup`.

    Returns
    -------
    PipelineConfig

    Raises
    ------
    ConfigError
        An option the model kind does not read, given away from its default (naming the option, the model and
        why); a built-in model without a stature or mass the files can give (``--model planar``:
        :func:`planar_id_config`'s refusals).
    """
    ops = _model_ops_for(setup.model)
    ops.check_setup(setup)
    return ops.config(setup)


@_reading_each_file_once()  # the markers and ground reactions serve the subject, the lab vertical and the stages
def run_id_setup(setup: IdSetup, /, *, quiet: bool = False) -> dict:
    """Run one ``biodyn id`` set-up: the stages of its model's kind, outputs written; returns the results dict.

    The model's kind (:func:`_model_ops_for`: an ``.osim`` file, ``18seg``, ``planar``) declares the options it
    reads and refuses any other given away from its default (which it would ignore); every kind runs
    :func:`~biodyn.pipeline.run_pipeline` on :func:`id_config` of the set-up (``output.layout = "id"``: read →
    kinematics → dynamics → ``biodyn id``'s files, the Plug-in Gait outputs of ``18seg`` on a ``.c3d``; ``planar``:
    :func:`planar_id_config`, as :func:`run_planar_id`); no stage asks which model it has.

    Parameters
    ----------
    setup : IdSetup
        From :func:`id_setup`.
    quiet : bool, keyword-only
        No progress output and no summary lines.

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    ops = _model_ops_for(setup.model)
    ops.check_setup(setup)
    return ops.run_id(setup, quiet=quiet)


def run_planar_id(*, grf, method: str, out, markers, height_m=None, mass_kg=None, time_range=None,
                  quiet: bool = False, uncertainty: str = "lab") -> dict:
    """``biodyn id --model planar``: the sagittal chain of Cahouët et al. (2002), feet at rest on one plate.

    :func:`~biodyn.pipeline.run_pipeline` on :func:`planar_id_config` (``output.layout = "id"``): the planar back
    end of the pipeline (:mod:`biodyn.pipeline._backends._planar`: joint angles from the ankle, hip, shoulder and
    wrist markers, 6 Hz / 9 Hz filters, centred differences, top-down / bottom-up / optimal) writes the same files as
    the 3D command: ``inverse_dynamics.sto`` (``<joint>_moment``), ``kinematics_*.sto``, ``id_arrays.npz`` (``q`` =
    joint angles (N, n) [rad]) and ``results.json`` (residual norms: the planar residual force (fx, fy) [N] and
    moment (Mz) [N·m] of the method, Cahouët's "residual at the top-most segment").

    Parameters
    ----------
    grf : path, keyword-only
        Force file (.mot/.sto with OpenSim GRF columns, or .c3d).
    method : {"top-down", "bottom-up", "optimal"}, keyword-only
        Inverse-dynamics method (``top_down`` ... accepted too).
    out : path, keyword-only
        Output directory (created).
    markers : path, keyword-only
        Marker file (.trc/.c3d) with the ankle, hip, shoulder and wrist markers.
    height_m, mass_kg : float, keyword-only
        Subject stature [m] and mass [kg] (the chain is scaled from them).
    time_range : (2,) sequence of float or None, keyword-only
        Analysis window [s].
    quiet : bool, keyword-only
        No summary line.
    uncertainty : {"lab", "sensor"}, keyword-only
        The optimal method's weights (``inverse_dynamics.uncertainty`` of the planar back end).

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    from biodyn.pipeline._stages import run_pipeline

    cfg = planar_id_config(grf=grf, method=method, markers=markers, height_m=height_m, mass_kg=mass_kg,
                           time_range=time_range, uncertainty=uncertainty)
    return run_pipeline(cfg, out=out, quiet=quiet).results
