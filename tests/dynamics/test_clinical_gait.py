"""compute_clinical_gait on Vicon's trial: PiG-named curves, units, NaN where the load is unknown, bad input."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from biodyn.dynamics.clinical_gait import compute_clinical_gait
from biodyn.errors import ConfigError
from biodyn.trial import SubjectData, Trial


@pytest.fixture(scope="module")
def pig(shared_data):
    from biodyn.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Motion3_FF.c3d")


@pytest.mark.data
def test_columns_named_and_signed_as_plug_in_gait(pig):
    cg = compute_clinical_gait(pig, inertia="plug-in-gait")
    cols = cg.columns()
    assert {"LHipAngles_X", "RKneeMoment_Y", "RAnklePower_Z"} <= set(cols)
    assert len(cols) == 2 * 3 * 7
    out = pig.markers.meta["model_outputs"]
    # late-stance ankle: plantar-flexor moment ≈ +1.6 N·m/kg and power generation, as PiG reports them
    m = cols["LAnkleMoment_X"]
    assert 1.4 < np.nanmax(m) < 1.8
    assert np.nanmax(m) == pytest.approx(np.nanmax(out["LAnkleMoment"][cg.frames, 0]) / 1000.0, rel=0.03)
    assert np.nanmax(cols["LAnklePower_Z"]) > 2.0
    # the right foot lands off the plates once: its moments are NaN there, not swing values
    assert np.isnan(cols["RKneeMoment_X"]).any() and (~cg.measured["R"]).sum() == np.isnan(cols["RKneeMoment_X"]).sum()
    assert cg.events["L"].source == "c3d EVENT group"


@pytest.mark.data
def test_isb_and_proximal_frame_options(pig):
    a = compute_clinical_gait(pig)
    b = compute_clinical_gait(pig, conventions="isb", moment_frame="proximal")
    np.testing.assert_allclose(a.angles["LKneeAngles"], b.angles["LKneeAngles"])  # same JCS for the knee
    # the ankle sequences differ out of the sagittal plane only slightly during gait
    assert np.nanmax(np.abs(a.angles["LAnkleAngles"][:, 0] - b.angles["LAnkleAngles"][:, 0])) < 3.0
    assert not np.allclose(a.moments["LKneeMoment"], b.moments["LKneeMoment"], equal_nan=True)


def test_no_measurements_is_a_one_line_error():
    from biodyn.timeseries import TimeSeries

    labels = ("LASI", "RASI", "LPSI", "RPSI")
    ts = TimeSeries(np.arange(20) / 100.0, np.random.default_rng(0).normal(size=(20, 4, 3)), labels=labels,
                    unit="m", frame="lab")
    with pytest.raises(ConfigError, match="Bodymass"):
        compute_clinical_gait(Trial(markers=ts, subject=SubjectData()))


@pytest.mark.data
def test_static_trial_gives_the_foot_offsets_when_processing_lacks_them(shared_data):
    """FunctionalWalk without its PROCESSING offsets, FunctionalStatic.c3d with the flat-foot option instead: the
    sagittal ankle angle stays within 1° RMS of Vicon's."""
    from biodyn.io.c3d import read_c3d
    from biodyn.models.marker_model import SubjectMeasurements

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        walk = read_c3d(shared_data / "c3d_gait_samples/btk_others/FunctionalWalk.c3d")
        static = read_c3d(shared_data / "c3d_gait_samples/btk_others/FunctionalStatic.c3d")
        extra = {k: v for k, v in walk.subject.extra.items() if "Static" not in k}
        meas = SubjectMeasurements.from_mapping(extra)
    with pytest.raises(ConfigError, match="static"):
        compute_clinical_gait(walk, measurements=meas)
    cg = compute_clinical_gait(walk, measurements=meas, static=static, flat_foot=True)
    assert any("static trial" in n for n in cg.notes)
    ref = walk.markers.meta["model_outputs"]["LAnkleAngles"][cg.frames, 0]
    ok = np.isfinite(ref) & (ref != 0)
    assert np.sqrt(np.mean((cg.angles["LAnkleAngles"][ok, 0] - ref[ok]) ** 2)) < 1.0


@pytest.mark.data
def test_moving_the_lab_changes_nothing(pig):
    """Metamorphic: the whole trial (markers, plates) turned 37° about the vertical and shifted gives the same
    angles, moments and powers (every frame, every wrench handled about its own point)."""
    from dataclasses import replace

    a = np.radians(37.0)
    Q = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    shift = np.array([1.3, -0.4, 0.0])
    mk = pig.markers
    moved = mk.with_values(mk.values @ Q.T + shift)
    plates = []
    for p in pig.force_plates:
        f = p.force @ Q.T
        o = Q @ p.origin + shift
        # moment about the moved origin: the same physical moment, turned
        plates.append(replace(p, force=f, moment=p.moment @ Q.T, cop=p.cop @ Q.T + shift,
                              free_moment=p.free_moment @ Q.T, origin=o, corners=p.corners @ Q.T + shift))
    b = compute_clinical_gait(replace(pig, markers=moved, force_plates=tuple(plates)))
    c = compute_clinical_gait(pig)
    for name in c.angles:
        np.testing.assert_allclose(b.angles[name], c.angles[name], atol=1e-8)
    for name in c.moments:
        np.testing.assert_allclose(b.moments[name], c.moments[name], atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(b.powers[name.replace("Moment", "Power")], c.powers[name.replace("Moment", "Power")],
                                   atol=1e-6, equal_nan=True)


@pytest.mark.data
def test_isb_ankle_moments_are_the_same_vector_in_the_calcaneus_frame(pig, shared_data):
    """ISB with the static trial: the ankle moment is the same vector (equal norm) in Wu et al.'s calcaneus axes; the
    sagittal ankle angle moves by a constant (the static posture), the knee is untouched; without a static trial
    the note says the calcaneus frame could not be built."""
    from biodyn.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        st = read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Calibration3_FF.c3d")
    a = compute_clinical_gait(pig, static=st)
    b = compute_clinical_gait(pig, static=st, conventions="isb")
    for s in "LR":
        ma, mb = a.moments[f"{s}AnkleMoment"], b.moments[f"{s}AnkleMoment"]
        ok = np.isfinite(ma).all(axis=1)
        np.testing.assert_allclose(np.linalg.norm(mb[ok], axis=1), np.linalg.norm(ma[ok], axis=1), atol=1e-9)
        assert np.corrcoef(ma[ok, 0], mb[ok, 0])[0, 1] > 0.999
        d = b.angles[f"{s}AnkleAngles"][:, 0] - a.angles[f"{s}AnkleAngles"][:, 0]
        assert np.std(d) < 0.5 and 0.5 < abs(np.mean(d)) < 10.0
        np.testing.assert_array_equal(a.angles[f"{s}KneeAngles"], b.angles[f"{s}KneeAngles"])
    assert any("calcaneus frame" in n for n in b.notes)
    c = compute_clinical_gait(pig, conventions="isb")
    assert any("needs a neutral (static) trial" in n for n in c.notes)


@pytest.mark.data
def test_isb_femur_and_tibia_from_medial_markers_when_the_trial_has_them(pig):
    """ISB (Wu et al. 2002) with medial knee and ankle markers: the knee/ankle centres are the epicondyles'/malleoli's
    midpoints, said in the notes. Metamorphic: medial markers placed as the mirror images of KNE/ANK through the
    file's own PiG centres (LFEO, LTIO) give the same centres (< 0.5 mm) and ISB angles within 0.5° of the ISB angles
    of the chord construction; without them the notes say the axes are Plug-in Gait's."""
    from dataclasses import replace

    from biodyn.timeseries import TimeSeries

    m = pig.markers
    add = {f"{s}KNEin": 2 * m.get(f"{s}FEO") - m.get(f"{s}KNE") for s in "LR"}
    add.update({f"{s}ANKin": 2 * m.get(f"{s}TIO") - m.get(f"{s}ANK") for s in "LR"})
    mk = TimeSeries(m.time, np.concatenate([m.values, np.stack(list(add.values()), axis=1)], axis=1),
                    labels=tuple(m.labels) + tuple(add), unit=m.unit, frame=m.frame, meta=m.meta)
    with_medial = compute_clinical_gait(replace(pig, markers=mk), conventions="isb", inertia="plug-in-gait")
    chord = compute_clinical_gait(pig, conventions="isb", inertia="plug-in-gait")
    assert with_medial.model.methods["L"] == {"knee": "medial", "ankle": "medial"}
    assert chord.model.methods["L"]["knee"].startswith("chord")
    assert any("ISB femur: Wu et al. (2002)'s, from the epicondyles (LKNEin, RKNEin" in n for n in with_medial.notes)
    assert any("ISB tibia: no medial ankle marker" in n for n in chord.notes)
    assert np.array_equal(with_medial.frames, chord.frames)
    for s in "LR":
        for j in ("KJC", "AJC"):
            d = np.linalg.norm(with_medial.model.joint_centres[s + j] - chord.model.joint_centres[s + j], axis=1)
            assert np.nanmax(d) < 5e-4, (s, j, np.nanmax(d))
        for j in ("Hip", "Knee", "Ankle"):
            a, b = with_medial.angles[f"{s}{j}Angles"], chord.angles[f"{s}{j}Angles"]
            assert np.nanmax(np.abs(a - b)) < 0.5, (s, j, np.nanmax(np.abs(a - b), axis=0))
