"""The seed-1 18-segment, 57-DOF model: structure, mass bookkeeping (de Leva and seed-1 methods), geometry,
and the transfer of the pure-data spec into Pinocchio."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.anthropometry.deleva import DELEVA_FEMALE, DELEVA_MALE, scale_deleva_segments
from biodyn.anthropometry.vaughan import LowerLimbMeasurements, estimate_lower_limb_segments
from biodyn.errors import ConfigError
from biodyn.models import ModelSpec, segments18_spec, standing_configuration
from biodyn.engines import build_18seg, build_pinocchio_model
from biodyn.models.segments18 import JOINT_NAMES, LOWER_LIMBS, SEGMENT_NAMES, UPPER_BODY
from _tiers import examples

MEAS = LowerLimbMeasurements(thigh_length_m=0.44, mid_thigh_circumference_m=0.52, calf_length_m=0.43,
                             calf_circumference_m=0.38, foot_length_m=0.27, malleolus_height_m=0.072,
                             malleolus_width_m=0.072, foot_breadth_m=0.10)


def test_structure_matches_seed_1():
    spec = segments18_spec(height_m=1.82, mass_kg=85.0)
    assert len(spec.segments) == 18 and spec.names == SEGMENT_NAMES
    kinds = {n.rsplit("_", 1)[0] for n in SEGMENT_NAMES}
    assert kinds == {"pelvis", "torso", "neck", "head", "thigh", "shank", "hindfoot", "forefoot", "arm", "forearm",
                     "hand"}
    parents = {s.name: s.parent for s in spec.segments}
    assert parents["pelvis"] is None
    for side in "rl":
        assert [parents[f"{c}_{side}"] for c in ("thigh", "shank", "hindfoot", "forefoot")] == \
               ["pelvis", f"thigh_{side}", f"shank_{side}", f"hindfoot_{side}"]
        assert [parents[f"{c}_{side}"] for c in ("arm", "forearm", "hand")] == ["torso", f"arm_{side}",
                                                                               f"forearm_{side}"]
    assert (parents["torso"], parents["neck"], parents["head"]) == ("pelvis", "torso", "neck")
    eng = build_18seg(height_m=1.82, mass_kg=85.0)
    assert (eng.nq, eng.nv) == (75, 57)  # free flyer (7/6) + 17 spherical joints (4/3)
    assert [eng.model.joints[j].shortname() for j in range(1, 19)] == \
           ["JointModelFreeFlyer"] + ["JointModelSpherical"] * 17
    assert tuple(eng.model.names[1:]) == JOINT_NAMES


@settings(max_examples=examples(30), deadline=None)
@given(height=st.floats(1.4, 2.1), mass=st.floats(40.0, 130.0), sex=st.sampled_from(["male", "female"]))
def test_total_mass_equals_subject_mass(height, mass, sex):
    spec = segments18_spec(height_m=height, mass_kg=mass, sex=sex)
    assert spec.total_mass == pytest.approx(mass, rel=1e-13)


def test_de_leva_path_masses():
    M = 85.0
    spec = segments18_spec(height_m=1.82, mass_kg=M)
    t = DELEVA_MALE
    m = {s.name: s.mass for s in spec.segments}
    # lower limbs straight from the table, upper body rescaled by k (≈ 1: de Leva's male fractions add up to 1)
    assert m["thigh_r"] == pytest.approx(t["thigh"].mass * M, rel=1e-14)
    assert m["shank_l"] == pytest.approx(t["shank_2"].mass * M, rel=1e-14)
    assert m["hindfoot_r"] + m["forefoot_r"] == pytest.approx(t["foot"].mass * M, rel=1e-13)
    upper = sum(m[n] for n in UPPER_BODY)
    k = upper / (M * (t["head"].mass + t["upper_trunk"].mass + t["middle_trunk"].mass + t["lower_trunk"].mass
                      + 2 * (t["upper_arm"].mass + t["forearm"].mass + t["hand"].mass)))
    assert k == pytest.approx(1.0, abs=1e-12)
    assert m["torso"] == pytest.approx(k * (t["upper_trunk"].mass + t["middle_trunk"].mass) * M, rel=1e-13)
    assert m["pelvis"] == pytest.approx(k * t["lower_trunk"].mass * M, rel=1e-13)
    assert m["neck"] + m["head"] == pytest.approx(k * t["head"].mass * M, rel=1e-13)


def test_seed_method_lower_limbs_from_regressions_then_second_scaling():
    M, H = 85.0, 1.82
    spec = segments18_spec(height_m=H, mass_kg=M, measurements=MEAS)
    reg = estimate_lower_limb_segments(MEAS, mass_kg=M)
    m = {s.name: s.mass for s in spec.segments}
    for side in "rl":
        assert m[f"thigh_{side}"] == pytest.approx(reg["thigh"].mass_kg, rel=1e-14)
        assert m[f"shank_{side}"] == pytest.approx(reg["shank"].mass_kg, rel=1e-14)
        assert m[f"hindfoot_{side}"] + m[f"forefoot_{side}"] == pytest.approx(reg["foot"].mass_kg, rel=1e-13)
    lower = sum(m[n] for n in LOWER_LIMBS)
    # upper body: de Leva scaled, then all multiplied by k = (M − lower) / upper_de_Leva
    plain = segments18_spec(height_m=H, mass_kg=M)
    pm = {s.name: s.mass for s in plain.segments}
    k_plain = sum(pm[n] for n in UPPER_BODY) / (M - sum(pm[n] for n in LOWER_LIMBS))
    k = (M - lower) / (sum(pm[n] for n in UPPER_BODY) / k_plain)
    for n in UPPER_BODY:
        assert m[n] == pytest.approx(pm[n] / k_plain * k, rel=1e-12), n
        if n == "neck":
            continue  # its length (and so its cylinder inertia) closes the stature, which the leg lengths change
        si, sp = spec.segment(n).inertia_matrix, plain.segment(n).inertia_matrix
        assert np.allclose(si, sp / k_plain * k, rtol=1e-12, atol=0), n
    assert spec.total_mass == pytest.approx(M, rel=1e-14)
    # the measured lengths define the leg geometry
    assert spec.segment("shank_r").joint_offset[1] == pytest.approx(-MEAS.thigh_length_m)
    assert spec.segment("hindfoot_l").joint_offset[1] == pytest.approx(-MEAS.calf_length_m)
    thigh_I = np.diag(spec.segment("thigh_r").inertia_matrix)
    assert thigh_I[2] == pytest.approx(reg["thigh"].moments_kgm2[0])  # flexion about the medio-lateral axis z
    assert thigh_I[0] == pytest.approx(reg["thigh"].moments_kgm2[1])  # abduction about the a-p axis x
    assert thigh_I[1] == pytest.approx(reg["thigh"].moments_kgm2[2])  # rotation about the long axis y


def test_foot_split_keeps_foot_mass_cm_and_inertia():
    M, H = 70.0, 1.70
    spec = segments18_spec(height_m=H, mass_kg=M, sex="female")
    ft = scale_deleva_segments(height_m=H, mass_kg=M, sex="female", names=("foot",))["foot"]
    hf, ff = spec.segment("hindfoot_r"), spec.segment("forefoot_r")
    off = np.asarray(ff.joint_offset)  # forefoot frame origin (MTP) in the hindfoot frame
    parts = [(hf.mass, np.asarray(hf.com), hf.inertia_matrix), (ff.mass, off + ff.com, ff.inertia_matrix)]
    m = sum(p[0] for p in parts)
    c = sum(p[0] * p[1] for p in parts) / m
    Ic = sum(p[2] + p[0] * ((p[1] - c) @ (p[1] - c) * np.eye(3) - np.outer(p[1] - c, p[1] - c)) for p in parts)
    heel = np.asarray(spec.points["hindfoot_r"]["heel"])
    assert m == pytest.approx(ft.mass_kg, rel=1e-13)
    assert c[0] - heel[0] == pytest.approx(ft.com_m, rel=1e-12)  # de Leva: CM 40.14 % of HEEL→TTIP (female)
    # principal moments (long → x, sagittal → y, transverse → z) preserved on the diagonal
    assert np.allclose(np.diag(Ic), [ft.moments_kgm2[2], ft.moments_kgm2[0], ft.moments_kgm2[1]], rtol=1e-12)
    assert DELEVA_FEMALE["foot"].com == pytest.approx(ft.com_m / ft.length_m)


def test_neutral_stance_geometry():
    H = 1.75
    spec = segments18_spec(height_m=H, mass_kg=70.0)
    eng = build_18seg(height_m=H, mass_kg=70.0)
    q = standing_configuration(spec)
    # heels on the floor, vertex at the stature (the neck length closes the stature)
    pos = eng.point_positions(q, ["hindfoot_r", "hindfoot_l", "head"],
                              [spec.points["hindfoot_r"]["heel"], spec.points["hindfoot_l"]["heel"],
                               spec.points["head"]["vertex"]])
    assert np.allclose(pos[:2, 1], 0.0, atol=1e-14)
    assert pos[2, 1] == pytest.approx(H, rel=1e-14)
    # body frames are aligned with ground and sit where the spec says; right is +z
    R, p = eng.body_placements(q)
    expect = spec.neutral_positions()
    for i, b in enumerate(eng.body_names):
        assert np.allclose(R[i], np.eye(3), atol=1e-15)
        assert np.allclose(p[i], expect[b] + [0, q[1], 0], atol=1e-14), b
    assert expect["thigh_r"][2] > 0 > expect["thigh_l"][2]
    assert expect["forefoot_r"][0] > expect["hindfoot_r"][0]  # toes point forward (+x)
    # the distal point of each chain segment is its child's joint (pelvis: mid-hip; torso: the neck joint)
    for s in spec.segments:
        for c in spec.segments:
            if c.parent == s.name and c.name.split("_")[0] not in ("thigh", "arm", "torso"):
                assert np.allclose(s.distal_point, c.joint_offset), (s.name, c.name)


def test_pinocchio_model_carries_the_spec_inertias():
    spec = segments18_spec(height_m=1.78, mass_kg=71.0, sex="female", measurements=MEAS)
    model = build_pinocchio_model(spec)
    for s in spec.segments:
        j = model.getJointId(s.joint)
        Y = model.inertias[j]
        assert Y.mass == pytest.approx(s.mass, rel=1e-15)
        assert np.allclose(Y.lever, s.com, atol=1e-16)
        assert np.allclose(Y.inertia, s.inertia_matrix, rtol=1e-14, atol=1e-18)
        assert np.allclose(model.jointPlacements[j].translation, s.joint_offset, atol=1e-16)
    assert np.allclose(model.gravity.linear, [0.0, -9.81, 0.0])
    assert np.allclose(build_pinocchio_model(spec, gravity=(0, 0, -9.8)).gravity.linear, [0, 0, -9.8])


def test_spec_is_immutable_and_validated():
    spec = segments18_spec(height_m=1.8, mass_kg=80.0)
    with pytest.raises(AttributeError):
        spec.segments[0].mass = 1.0  # type: ignore[misc]
    segs = list(spec.segments)
    with pytest.raises(ConfigError, match="depth-first"):
        ModelSpec("bad", tuple(segs[:4] + segs[10:14] + segs[4:10] + segs[14:]), 1.8, 80.0)
    with pytest.raises(ConfigError, match="height_m must be a stature in metres"):
        segments18_spec(height_m=182.0, mass_kg=80.0)
    with pytest.raises(ConfigError, match="lengths add up to more than the stature"):
        segments18_spec(height_m=1.2, mass_kg=40.0, measurements=MEAS)


def test_leg_lengths_set_the_thighs_shanks_and_scale_de_levas_inertia():
    """Given joint-centre lengths: those offsets, de Leva's mass, CM fraction and radii of gyration ∝ length."""
    from biodyn.models.segments18 import LegLengths

    H, M = 1.76, 74.0
    legs = {"r": LegLengths(0.390, 0.425), "l": LegLengths(0.396, 0.423)}
    a = segments18_spec(height_m=H, mass_kg=M)
    b = segments18_spec(height_m=H, mass_kg=M, leg_lengths=legs, hip_width_m=0.158)
    assert b.total_mass == pytest.approx(M, abs=1e-9)
    for side, sg in (("r", 1.0), ("l", -1.0)):
        assert b.segment(f"thigh_{side}").joint_offset[2] == pytest.approx(sg * 0.079)
        assert b.segment(f"shank_{side}").joint_offset == pytest.approx((0.0, -legs[side].thigh_m, 0.0))
        assert b.segment(f"hindfoot_{side}").joint_offset == pytest.approx((0.0, -legs[side].shank_m, 0.0))
        for seg, L, L0 in ((f"thigh_{side}", legs[side].thigh_m, -a.segment(f"shank_{side}").joint_offset[1]),
                           (f"shank_{side}", legs[side].shank_m, -a.segment(f"hindfoot_{side}").joint_offset[1])):
            sa, sb = a.segment(seg), b.segment(seg)
            assert sb.mass == pytest.approx(sa.mass, rel=1e-12)  # de Leva's fraction of the body mass
            assert sb.com[1] / L == pytest.approx(sa.com[1] / L0, rel=1e-12)  # CM fraction of the length
            assert np.diag(sb.inertia_matrix) == pytest.approx(np.diag(sa.inertia_matrix) * (L / L0) ** 2, rel=1e-12)
    # the upper body is de Leva's, the neck closes the stature with the right leg
    assert b.segment("torso").inertia == a.segment("torso").inertia
    dn = b.segment("head").joint_offset[1] - a.segment("head").joint_offset[1]
    assert dn == pytest.approx((-a.segment("shank_r").joint_offset[1] - 0.390)
                               + (-a.segment("hindfoot_r").joint_offset[1] - 0.425))
    assert "joint-centre lengths" in b.method and "0.1580 m apart" in b.method


def test_leg_lengths_equal_to_the_height_scaled_ones_give_the_default_model():
    """Metamorphic: the de Leva lengths and the default hip width passed explicitly reproduce the default spec."""
    from biodyn.models.segments18 import Geometry, LegLengths

    H, M = 1.68, 60.0
    a = segments18_spec(height_m=H, mass_kg=M)
    legs = {s: LegLengths(-a.segment(f"shank_{s}").joint_offset[1], -a.segment(f"hindfoot_{s}").joint_offset[1])
            for s in "rl"}
    b = segments18_spec(height_m=H, mass_kg=M, leg_lengths=legs, hip_width_m=Geometry().hip_width_ratio * H)
    for sa, sb in zip(a.segments, b.segments):
        assert sa.name == sb.name
        for f in ("joint_offset", "com", "distal_point"):
            assert getattr(sb, f) == pytest.approx(getattr(sa, f), abs=1e-12), (sa.name, f)
        assert sb.mass == pytest.approx(sa.mass, rel=1e-12)
        assert np.asarray(sb.inertia) == pytest.approx(np.asarray(sa.inertia), rel=1e-9, abs=1e-15)


def test_leg_lengths_errors_name_the_parameter():
    """Millimetres, both length sources, a missing side, a hip width in mm: one-line errors naming the parameter."""
    from biodyn.models.segments18 import LegLengths

    with pytest.raises(ConfigError, match="thigh_m"):
        LegLengths(390.0, 0.42)  # millimetres
    legs = {"r": LegLengths(0.39, 0.42), "l": LegLengths(0.39, 0.42)}
    with pytest.raises(ConfigError, match="not both"):
        segments18_spec(height_m=1.8, mass_kg=80.0, leg_lengths=legs, measurements=MEAS)
    with pytest.raises(ConfigError, match="'r' and 'l'"):
        segments18_spec(height_m=1.8, mass_kg=80.0, leg_lengths={"r": legs["r"]})
    with pytest.raises(ConfigError, match="hip_width_m"):
        segments18_spec(height_m=1.8, mass_kg=80.0, hip_width_m=158.0)


def test_lengths_from_info_rebuilds_the_runs_model():
    """``info.segment_lengths`` as ``load_model`` writes it → the same spec; the height model → {}; malformed → error."""
    from biodyn.models.segments18 import lengths_from_info

    info = {"source": "marker-defined joint centres", "thigh_m": {"L": 0.3963, "R": 0.3901},
            "shank_m": {"L": 0.4230, "R": 0.4252}, "hip_width_m": 0.1585}
    kw = lengths_from_info(info)
    spec = segments18_spec(height_m=1.76, mass_kg=74.0, **kw)
    assert -spec.segment("shank_l").joint_offset[1] == pytest.approx(0.3963)
    assert -spec.segment("hindfoot_r").joint_offset[1] == pytest.approx(0.4252)
    assert spec.segment("thigh_r").joint_offset[2] == pytest.approx(0.1585 / 2)
    assert lengths_from_info(None) == {} and lengths_from_info({"source": "height", "why": "…"}) == {}
    with pytest.raises(ConfigError, match="hip_width_m"):
        lengths_from_info({k: v for k, v in info.items() if k != "hip_width_m"})


def test_measured_feet_set_the_foot_and_the_ankle_height():
    """A leg's foot_m / ankle_height_m: de Leva's foot scaled to that length (mass kept, CM ∝ length, inertia ∝
    length²), the heel/toe points at that ankle height; the neck still closes the stature; out-of-range values are
    one-line errors naming the field."""
    from biodyn.models.segments18 import LegLengths

    H, M = 1.76, 74.0
    plain = {"r": LegLengths(0.390, 0.425), "l": LegLengths(0.396, 0.423)}
    feet = {"r": LegLengths(0.390, 0.425, foot_m=0.2333, ankle_height_m=0.0661),
            "l": LegLengths(0.396, 0.423, foot_m=0.2400, ankle_height_m=0.0609)}
    a = segments18_spec(height_m=H, mass_kg=M, leg_lengths=plain)
    b = segments18_spec(height_m=H, mass_kg=M, leg_lengths=feet)
    assert b.total_mass == pytest.approx(M, abs=1e-9)
    L0 = scale_deleva_segments(height_m=H, mass_kg=M, names=("foot",))["foot"].length_m
    for side in "rl":
        ma = a.segment(f"hindfoot_{side}").mass + a.segment(f"forefoot_{side}").mass
        mb = b.segment(f"hindfoot_{side}").mass + b.segment(f"forefoot_{side}").mass
        assert mb == pytest.approx(ma, rel=1e-12)
        heel, toe = b.points[f"hindfoot_{side}"]["heel"], b.points[f"forefoot_{side}"]["toe_tip"]
        mtp = b.points[f"hindfoot_{side}"]["distal"]
        assert heel[1] == pytest.approx(-feet[side].ankle_height_m, abs=1e-12)
        assert (mtp[0] + toe[0]) - heel[0] == pytest.approx(feet[side].foot_m, abs=1e-12)
        assert a.points[f"hindfoot_{side}"]["heel"][1] == pytest.approx(-0.039 * H, abs=1e-12)
        assert (a.points[f"hindfoot_{side}"]["distal"][0] + a.points[f"forefoot_{side}"]["toe_tip"][0]
                - a.points[f"hindfoot_{side}"]["heel"][0]) == pytest.approx(L0, abs=1e-12)
    dn = b.segment("head").joint_offset[1] - a.segment("head").joint_offset[1]
    assert dn == pytest.approx(0.039 * H - 0.0661, abs=1e-12)  # the right ankle height enters the neck
    with pytest.raises(ConfigError, match="LegLengths.foot_m must be a foot length"):
        LegLengths(0.39, 0.42, foot_m=233.0)
    with pytest.raises(ConfigError, match="LegLengths.ankle_height_m"):
        LegLengths(0.39, 0.42, ankle_height_m=float("nan"))
