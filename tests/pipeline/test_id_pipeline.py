"""`biodyn id` is `run_pipeline` with ``output.layout = "id"``: the set-up keys of every id option, the refusals of the
back ends that do not read them, and the same numbers as the 3D stages composed by hand."""
from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from biodyn.errors import ConfigError
from biodyn.pipeline import PipelineConfig, format_config, parse_config
from biodyn.pipeline._config import check_backend_config
from biodyn.pipeline._id import id_config, run_id
from biodyn.pipeline._id_dynamics import run_inverse_dynamics
from biodyn.pipeline._id_models import load_model
from biodyn.pipeline._id_setup import id_setup
from biodyn.pipeline._id_subject import trial_model_arguments
from biodyn.pipeline._id_write import write_id_outputs
from biodyn.pipeline._stages import run_pipeline

WALK = "opensim_subject01_walk1"


def _round_trip(cfg: PipelineConfig) -> PipelineConfig:
    return parse_config(tomllib.loads(format_config(cfg)), base_dir=cfg.base_dir)


def test_id_config_maps_every_osim_option_onto_a_set_up_key(tmp_path):
    """An .osim run's options (coordinates, ExternalLoads, window, GRF cut-off, coordinates-file reading, method,
    uncertainty) become set-up keys of the osim back end; the set-up round-trips through its TOML."""
    s = id_setup(model="m.osim", coordinates="ik.mot", grf="grf.mot", external_loads="el.xml", out=tmp_path,
                 method="optimal", grf_cutoff_hz=12.0, time_range=(0.4, 1.6), angle_unit="deg", couplers="file",
                 speeds="file", filter_method="none", uncertainty="sensor", engine="opensim")
    cfg = id_config(s)
    assert (cfg.model.kind, cfg.model.file, cfg.model.engine) == ("osim", "m.osim", "opensim")
    assert (cfg.trial.coordinates, cfg.trial.forces, cfg.trial.external_loads, cfg.trial.markers) == (
        "ik.mot", "grf.mot", "el.xml", "")
    assert (cfg.trial.time_start_s, cfg.trial.time_end_s) == (0.4, 1.6)
    assert (cfg.trial.angle_unit, cfg.trial.couplers, cfg.trial.speeds) == ("deg", "file", "file")
    assert (cfg.filter.coordinate_filter, cfg.filter.force_filter, cfg.filter.force_cutoff_hz) == ("none",
                                                                                                   "butterworth", 12.0)
    assert cfg.inverse_dynamics.methods == ["optimal"] and cfg.inverse_dynamics.uncertainty == "sensor"
    assert (cfg.output.layout, cfg.tracking.enabled, cfg.report.enabled) == ("id", False, False)
    assert _round_trip(cfg) == cfg
    # no --grf-cutoff: the plates are resampled unfiltered, as biodyn id does
    plain = id_config(id_setup(model="m.osim", coordinates="ik.mot", grf="grf.mot", out=tmp_path))
    assert plain.filter.force_filter == "none" and plain.inverse_dynamics.methods == ["bottom_up"]
    assert (plain.trial.time_start_s, plain.trial.time_end_s) == (-np.inf, np.inf)


def test_id_config_maps_the_built_in_model_options(tmp_path):
    """18seg: subject, static, marker set, coordinate filter, rate, Plug-in Gait options; the model is built as
    biodyn id builds it (model.segment_lengths = "trial")."""
    s = id_setup(model="18seg", markers="walk.trc", grf="grf.mot", out=tmp_path, height_m=1.8, mass_kg=72.5,
                 static="static.trc", markerset="plug_in_gait", filter_method="bspline", smoothing=0.01, rate_hz=100.0,
                 method="corrected", clinical={"conventions": "isb", "flat_foot": True})
    cfg = id_config(s)
    assert (cfg.model.kind, cfg.model.static, cfg.model.markerset, cfg.model.segment_lengths) == (
        "gait18", "static.trc", "plug_in_gait", "trial")
    assert (cfg.subject.height_m, cfg.subject.mass_kg) == (1.8, 72.5)
    assert (cfg.filter.coordinate_filter, cfg.filter.smoothing, cfg.filter.rate_hz) == ("bspline", 0.01, 100.0)
    assert cfg.inverse_dynamics.methods == ["corrected"]
    assert (cfg.clinical.conventions, cfg.clinical.flat_foot, cfg.clinical.inertia) == ("isb", "on", "")
    assert _round_trip(cfg) == cfg
    with pytest.raises(ConfigError, match=r"give --height \(m\) and --mass \(kg\)"):  # a .trc says no mass
        id_config(id_setup(model="18seg", markers="walk.trc", grf="grf.mot", out=tmp_path, height_m=1.8))
    with pytest.raises(ConfigError, match="--angle-unit is for an .osim model's coordinates file"):
        id_config(id_setup(model="18seg", coordinates="q.sto", grf="grf.mot", out=tmp_path, height_m=1.8,
                           mass_kg=70.0, angle_unit="deg"))


def test_id_keys_are_refused_by_the_back_ends_that_do_not_read_them():
    """A biodyn id key on the planar back end, or an id-layout key in the run layout, is refused in one line naming
    the key, the back end and the fix."""
    cases = [
        ({"trial": {"coordinates": "ik.mot"}}, r"trial\.coordinates = \"ik\.mot\" is not read by the model\.kind = "
                                                 r"'planar' back end \(the planar chain's angles come from"),
        ({"filter": {"force_filter": "none"}}, r"filter\.force_filter = \"none\" is not read by the model\.kind = "
                                                r"'planar' back end"),
        ({"model": {"kind": "gait18"}, "trial": {"couplers": "file"}}, r"trial\.couplers = \"file\" is not read by "
                                                                     r"the model\.kind = 'gait18' back end \(the "
                                                                     r"built-in model has no coupled coordinates\)"),
        ({"inverse_dynamics": {"methods": ["corrected"]}}, r"'corrected' is not a method of the model\.kind = "
                                                           r"'planar' back end"),
        ({"model": {"kind": "gait18"}, "filter": {"coordinate_filter": "bspline"}},
         r"filter\.coordinate_filter = \"bspline\" is not read by the model\.kind = 'gait18' back end with "
         r"output\.layout = 'run'.*set output\.layout = 'id'"),
        ({"model": {"kind": "osim", "file": "m.osim"}, "clinical": {"inertia": "deleva"}},
         r"clinical\.inertia = \"deleva\" is not read by the model\.kind = 'osim' back end"),
    ]
    for sections, message in cases:
        with pytest.raises(ConfigError, match=message) as exc:
            parse_config(sections, source="setup.toml")
        assert "\n" not in str(exc.value) and str(exc.value).startswith("setup.toml: ")
    cfg = PipelineConfig().replace(trial={"external_loads": "el.xml"})  # a set-up built in Python: same check
    with pytest.raises(ConfigError, match=r"trial\.external_loads .* 'planar' back end"):
        check_backend_config(cfg)


def test_the_id_layout_runs_one_method_without_tracking_or_report():
    base = {"model": {"kind": "osim", "file": "m.osim"}, "output": {"layout": "id"}}
    with pytest.raises(ConfigError, match=r"output\.layout = 'id' runs no tracking and no report stage: set "
                                          r"tracking\.enabled = false and report\.enabled = false"):
        parse_config({**base, "inverse_dynamics": {"methods": ["optimal"]}})
    with pytest.raises(ConfigError, match=r"writes the files of one method; inverse_dynamics\.methods lists 3"):
        parse_config({**base, "tracking": {"enabled": False}, "report": {"enabled": False}})
    for key, value in (("output", {"gen_force_file": "tau.sto"}), ("clinical", {"conventions": "isb"})):
        with pytest.raises(ConfigError, match=rf"{key}\.\w+ = \"\w+\.?\w*\": a key of the files of output\.layout = "
                                              r"'id' .*; set output\.layout = 'id' or remove it"):
            parse_config({"model": {"kind": "gait18"}, key: value})


def _assert_same_results(a: dict, b: dict, path: str = "") -> None:
    """``a`` and ``b`` (results.json) hold the same keys, strings and numbers (to 1e-9 relative)."""
    assert type(a) is type(b) or {type(a), type(b)} <= {int, float}, path
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same_results(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_results(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, nan_ok=True), path
    else:
        assert a == b, path


def _assert_same_arrays(d1, d2) -> None:
    z1, z2 = np.load(d1 / "id_arrays.npz"), np.load(d2 / "id_arrays.npz")
    assert set(z1.files) == set(z2.files)
    for k in z1.files:
        if z1[k].dtype.kind == "f":
            np.testing.assert_allclose(z1[k], z2[k], rtol=1e-9, atol=0, err_msg=k)
        else:
            np.testing.assert_array_equal(z1[k], z2[k], err_msg=k)


@pytest.mark.slow
def test_biodyn_id_on_an_osim_model_is_the_pipeline_and_the_stages_by_hand(shared_data, tmp_path):
    """gait2354's IK coordinates and GRF: run_id, run_pipeline(id_config(...)) and load_model →
    run_inverse_dynamics → write_id_outputs give the same results.json numbers and id_arrays.npz (1e-9)."""
    d = shared_data / WALK / "gait2354"
    model = str(d / "OutputReference" / "subject01_simbody.osim")
    opts = dict(model=model, coordinates=d / "OutputReference" / "subject01_walk1_ik.mot",
                grf=shared_data / WALK / "experimental" / "subject01_walk1_grf.mot",
                external_loads=d / "subject01_walk1_grf.xml", method="optimal", time_range=(0.4, 1.6),
                grf_cutoff_hz=12.0)
    res = run_id(**opts, out=tmp_path / "id", quiet=True)
    pr = run_pipeline(id_config(id_setup(**opts, out=tmp_path / "pipe")), out=tmp_path / "pipe", quiet=True)
    assert pr.success and pr.results_path == tmp_path / "pipe" / "results.json"
    o = {k: v for k, v in opts.items() if k != "model"}
    run = run_inverse_dynamics(load_model(model), **{k: v for k, v in o.items() if k != "grf_cutoff_hz"},
                               grf_cutoff_hz=12.0)
    hand = write_id_outputs(run, tmp_path / "hand")
    assert res["n_frames"] == 73 and res["method"] == "optimal" and res["engine"] == "opensim"
    _assert_same_results(res, pr.results)
    _assert_same_results(res, hand)
    _assert_same_results(res, json.loads((tmp_path / "pipe" / "results.json").read_text()))
    _assert_same_arrays(tmp_path / "id", tmp_path / "pipe")
    _assert_same_arrays(tmp_path / "id", tmp_path / "hand")
    for name in ("inverse_dynamics.sto", "kinematics_q.sto", "kinematics_a.sto", "kinematics_a_measured.sto"):
        assert (tmp_path / "id" / name).read_bytes() == (tmp_path / "hand" / name).read_bytes(), name


@pytest.mark.slow
def test_biodyn_id_on_the_built_in_model_is_the_pipeline_and_the_stages_by_hand(shared_data, tmp_path):
    """Markers, a static trial and a GRF .mot on the 18-segment model (the window chosen from the foot contact):
    run_id and the stages by hand, the model built from the trial as biodyn id builds it, give the same numbers."""
    exp = shared_data / WALK / "experimental"
    opts = dict(markers=exp / "subject01_walk1.trc", grf=exp / "subject01_walk1_grf.mot", method="bottom-up")
    res = run_id(model="18seg", static=exp / "subject01_static.trc", height_m=1.8034, mass_kg=72.6, **opts,
                 out=tmp_path / "id", quiet=True)
    lm = load_model("18seg", height_m=1.8034, mass_kg=72.6, static=exp / "subject01_static.trc",
                    **trial_model_arguments(opts["markers"], opts["grf"]))
    hand = write_id_outputs(run_inverse_dynamics(lm, **opts), tmp_path / "hand")
    assert res["engine"] == "pinocchio" and res["n_frames"] > 100 and res["info"]["window"]["chosen"]
    _assert_same_results(res, hand)
    _assert_same_arrays(tmp_path / "id", tmp_path / "hand")


@pytest.mark.slow
def test_biodyn_id_on_the_planar_model_is_the_pipeline(tmp_path):
    """`biodyn id --model planar` = run_pipeline(planar_id_config(...)): the same files and numbers; the planar back
    end's own ID of the same set-up gives the moments of inverse_dynamics.sto."""
    from biodyn.io import read_sto
    from biodyn.pipeline._backends._planar import build_backend
    from biodyn.pipeline._id import run_planar_id
    from biodyn.pipeline._id_setup import planar_id_config
    from biodyn.pipeline._stages import prepare_trial, read_trial
    from biodyn.synthetic import write_synthetic_trial

    paths = write_synthetic_trial(tmp_path / "trial", duration_s=1.0)
    opts = dict(grf=paths["forces"], markers=paths["markers"], height_m=1.82, mass_kg=70.0, method="optimal")
    with pytest.warns(Warning):  # the plates' resampling onto the marker rate is said
        res = run_id(model="planar", **opts, out=tmp_path / "id", quiet=True)
        direct = run_planar_id(**opts, out=tmp_path / "direct", quiet=True)
    _assert_same_results(res, direct)
    _assert_same_arrays(tmp_path / "id", tmp_path / "direct")
    cfg = planar_id_config(**opts)
    assert (cfg.output.layout, cfg.inverse_dynamics.methods, cfg.inverse_dynamics.band_draws) == ("id", ["optimal"],
                                                                                                  0)
    backend = build_backend(cfg)
    with pytest.warns(Warning):
        prep = prepare_trial(read_trial(cfg), cfg, marker_names=backend.marker_names)
    mr = backend.inverse_dynamics(prep, backend.inverse_kinematics(prep), method="optimal")
    sto = read_sto(tmp_path / "id" / "inverse_dynamics.sto", rotational=())
    np.testing.assert_allclose(np.column_stack([sto.get(c) for c in sto.labels]), mr.moments, rtol=1e-6,
                               atol=1e-9)  # the .sto's printed precision
    assert res["method"] == "optimal" and res["n_frames"] == prep.time.size
