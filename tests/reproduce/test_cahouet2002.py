"""Re-run of Cahouët et al. (2002) with known truth: floors of issue 2 part 9 and the building blocks."""
import json

import numpy as np
import pytest

from biodyn.estimation.gum import compute_operator_matrix
from biodyn.reproduce.cahouet2002 import (
    SEED_FIGURES,
    CahouetExperiment,
    compute_angle_jacobian,
    compute_angle_resolution,
    compute_angles_from_markers,
    compute_marker_positions,
    design_arm_swing,
    run_experiment,
)
from biodyn.anthropometry.winter import build_cahouet_model
from biodyn.signal import differentiate_centred, differentiate_centred_second, filter_butterworth

JOINTS = ("ankle", "hip", "shoulder")


def test_truth_motion_has_exact_derivatives():
    cfg = CahouetExperiment()
    t, th, td, tdd = design_arm_swing(cfg)
    # fine-step numerical derivatives of the analytic profile agree with the analytic ones
    cfg_fine = CahouetExperiment(fs_hz=10_000.0)
    _, thf, tdf, tddf = design_arm_swing(cfg_fine)
    np.testing.assert_allclose(differentiate_centred(thf, fs_hz=1e4)[1:-1], tdf[1:-1], atol=1e-4)
    np.testing.assert_allclose(differentiate_centred_second(thf, fs_hz=1e4, step=1)[2:-2], tddf[2:-2], atol=1e-3)
    assert np.rad2deg(th[:, 2].max() - np.pi) == pytest.approx(150.0, abs=1e-9)  # peak flexion 150°
    assert np.rad2deg(th[0, 2] - np.pi) == pytest.approx(20.0)                  # arms in front at the start


def test_angles_from_markers_recover_the_truth_and_jacobian():
    cfg = CahouetExperiment()
    model, _ = build_cahouet_model(cfg.height_m, cfg.mass_kg)
    _, th, _, _ = design_arm_swing(cfg)
    mk = compute_marker_positions(model, th)
    np.testing.assert_allclose(compute_angles_from_markers(mk), th, atol=1e-12)
    H = compute_angle_jacobian(mk[::40])
    h = 1e-7
    for c in range(8):
        d = np.zeros((mk[::40].shape[0], 8))
        d[:, c] = h
        d = d.reshape(-1, 4, 2)
        fd = (compute_angles_from_markers(mk[::40] + d) - compute_angles_from_markers(mk[::40] - d)) / (2 * h)
        np.testing.assert_allclose(H[:, :, c], fd, atol=1e-6)
    # the angular resolution implied by 1 mm markers is far below the paper's 1°
    e = np.rad2deg(compute_angle_resolution(mk, cfg))
    assert (e > 0.05).all() and (e < 0.5).all()


def test_filter_matrix_from_impulses_is_the_filter(rng):
    N = 120
    F = compute_operator_matrix(lambda x: filter_butterworth(x, cutoff_hz=6.0, fs_hz=100.0), N)
    x = rng.normal(size=(N, 4))
    np.testing.assert_allclose(F @ x, filter_butterworth(x, cutoff_hz=6.0, fs_hz=100.0), atol=1e-12)


def _check_floors(res):
    grf = res["grf_rel_rms_pct"]["optimal"]
    for k, floor in SEED_FIGURES["grf_rel_rms_pct"]["optimal"].items():
        assert grf[k] <= floor, (k, grf[k], floor)
    mom = res["moment_rms_vs_truth_Nm"]
    for j in JOINTS:
        assert mom["optimal"][j] <= 1.05 * min(mom["pid"][j], mom["bottom_up"][j]), (j, mom)
        assert 0.9 <= res["gum_vs_monte_carlo_sigma_ratio"][j] <= 1.1, res["gum_vs_monte_carlo_sigma_ratio"]
    assert all(res["floors"].values()), res["floors"]
    # the optimal accelerations leave (almost) no residual at the top segment, bottom-up does
    top = res["top_residual_moment_rms_Nm"]
    assert top["optimal"] < 0.1 * top["bottom_up"]


def test_zero_seeds_is_refused():
    from biodyn.errors import ConfigError

    with pytest.raises(ConfigError, match=r"seeds must be >= 1.*found 0"):
        run_experiment(CahouetExperiment(), seeds=0)


def test_floors_with_five_seeds_and_500_monte_carlo_draws():
    res, _ = run_experiment(CahouetExperiment(n_monte_carlo=500), seeds=5, weightings=("paper_1deg",),
                            sensitivity=False)
    assert res["gum_monte_carlo"]["n_draws"] == 500
    _check_floors(res)


@pytest.mark.slow
def test_cli_writes_results_report_and_figures(tmp_path):
    from biodyn.cli import main

    main(["reproduce", "cahouet2002", "--out", str(tmp_path), "--seeds", "20", "--quiet"])
    res = json.loads((tmp_path / "results.json").read_text())
    for key in ("grf_rel_rms_pct", "acc_rel_rms_pct_diff_vs_opt", "moment_rms_vs_truth_Nm",
                "moment_abs_rms_vs_optimal_Nm", "top_residual_moment_rms_Nm", "gum_vs_monte_carlo_sigma_ratio"):
        assert key in res
    assert set(res["grf_rel_rms_pct"]) == {"diff", "optimal"}
    assert set(res["moment_rms_vs_truth_Nm"]) == {"pid", "bottom_up", "optimal"}
    assert res["seeds"] == 20
    _check_floors(res)
    for f in ("report.html", "fig2_accelerations.png", "fig3_ground_reactions.png", "fig4_joint_moments.png"):
        assert (tmp_path / f).stat().st_size > 1000
