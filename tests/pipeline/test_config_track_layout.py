"""The set-up of ``output.layout = "track"`` (``biodyn track``): the ``[tracking]`` keys the back ends declare, and
the keys each back end and layout refuses (one line naming the back end, the key and the fix)."""
from __future__ import annotations

import pytest

from biodyn.errors import ConfigError
from biodyn.pipeline import parse_config

_TRACK = {"trial": {"reference": "id_dir"}, "model": {"kind": "gait18"}, "tracking": {"drives": ["pd"]},
          "output": {"layout": "track"}}


def _with(base: dict, **sections) -> dict:
    return {**base, **{k: {**base.get(k, {}), **v} for k, v in sections.items()}}


def test_the_track_layout_reads_the_options_of_biodyn_track():
    cfg = parse_config(_with(_TRACK, tracking={"integrator": "rk4", "knot_spacing_s": 0, "reference_kind":
                                               "trapezoidal", "tune_pd_runs": 3, "dt_s": 0.002}))
    t = cfg.tracking
    assert (t.integrator, t.knot_spacing_s, t.reference_kind, t.tune_pd_runs, t.dt_s) == \
        ("rk4", 0.0, "trapezoidal", 3, 0.002)
    contact = parse_config({**_TRACK, "tracking": {"contact_model": "fit/contact_model.toml", "belt": "reference"}})
    assert contact.tracking.contact_model == "fit/contact_model.toml" and contact.tracking.belt == "reference"


@pytest.mark.parametrize("kind, extra, key", [
    ("planar", {}, "tracking.integrator"),
    ("osim", {"file": "m.osim"}, "tracking.contact_model"),
])
def test_a_tracking_key_the_back_end_does_not_read_is_refused_naming_it(kind, extra, key):
    sec, name = key.split(".")
    value = "rk4" if name == "integrator" else "c.toml"
    with pytest.raises(ConfigError, match=rf"{key} = \"{value}\" is not read by the model.kind = '{kind}' back end "
                                          r"\(.+\); remove"):
        parse_config({"model": {"kind": kind, **extra}, sec: {name: value}}, source="s.toml")


def test_a_track_only_key_in_the_run_layout_is_refused_naming_the_back_end():
    with pytest.raises(ConfigError, match=r"s.toml: tracking.knot_spacing_s = 0.02 is not read by the model.kind = "
                                          r"'gait18' back end with output.layout = 'run' \(.+\); remove .*'track'"):
        parse_config({"model": {"kind": "gait18"}, "tracking": {"knot_spacing_s": 0.02}}, source="s.toml")
    with pytest.raises(ConfigError, match=r"trial.reference .* 'osim' back end with output.layout = 'id'"):
        parse_config({"model": {"kind": "osim", "file": "m.osim"}, "trial": {"reference": "d"},
                      "inverse_dynamics": {"methods": ["bottom_up"]}, "tracking": {"enabled": False},
                      "report": {"enabled": False}, "output": {"layout": "id"}})


def test_the_track_layout_refuses_what_it_does_not_read():
    with pytest.raises(ConfigError, match=r"subject.mass_kg = 80.0 is not read by the model.kind = 'gait18' back end "
                                          r"with output.layout = 'track' \(it tracks the motion of trial.reference"):
        parse_config(_with(_TRACK, subject={"mass_kg": 80.0}))
    with pytest.raises(ConfigError, match=r"unknown key\(s\) gain in \[tracking\]"):
        parse_config(_with(_TRACK, tracking={"gain": 3.0}))
    with pytest.raises(ConfigError, match=r"output.layout = 'track' is not a layout of the model.kind = 'planar'"):
        parse_config({"output": {"layout": "track"}})


@pytest.mark.parametrize("tracking, message", [
    ({"drives": ["pd", "ctc"]}, r"runs one drive; tracking.drives lists 2"),
    ({"drives": ["ctc"], "tune_pd_runs": 2}, r"tracking.tune_pd_runs \(--tune-pd\) tunes the PD drive's gains"),
    ({"tune_pd_runs": -1}, r"tracking.tune_pd_runs must be a number of runs >= 0"),
    ({"knot_spacing_s": -0.01}, r"tracking.knot_spacing_s must be >= 0 s"),
    ({"contact_model": "c.toml", "integrator": "rk4"}, r"runs its own QP controller .*: remove tracking.drives, "
                                                       r"tracking.integrator"),
    ({"enabled": False}, r"set tracking.enabled = true"),
    ({"contact_model": "c.toml", "drives": ["open_loop", "pd", "ctc"], "pd_kp": 100.0},
     r"runs its own QP controller .*: remove tracking.pd_kp$"),
    ({"belt": "reference"}, r"tracking.belt = 'reference' is read with tracking.contact_model only"),
])
def test_the_track_layout_checks_its_tracking_options(tracking, message):
    with pytest.raises(ConfigError, match=message):
        parse_config(_with(_TRACK, tracking=tracking))


def test_the_track_layout_needs_a_reference():
    with pytest.raises(ConfigError, match=r"set trial.reference = 'DIR'"):
        parse_config({"model": {"kind": "gait18"}, "tracking": {"drives": ["pd"]}, "output": {"layout": "track"}})
