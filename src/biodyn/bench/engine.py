"""``biodyn bench engine --json FILE``: the Pinocchio engine's per-frame cost against bare Pinocchio calls.

One process, one model (the 18-segment, 57-DOF model of seed 1, 85 kg, 1.82 m), N = 600 frames of random states.
Timed, best of ``repeats`` back-to-back runs each:

* ``pin_rnea_loop`` — a bare Python loop of ``pin.rnea`` over the frames (the baseline);
* ``batch_id`` — :meth:`PinocchioEngine.inverse_dynamics_batch` without loads;
* ``batch_id_two_plates`` — the same with two ground-fixed plate wrenches (on both hindfeet);
* ``loop_id_two_plates`` — :meth:`PinocchioEngine.inverse_dynamics` frame by frame with the same wrenches;
* single calls: mass matrix, forward dynamics, RNEA and ABA derivatives.

Writes per-frame times [µs] and ``ratio_*_vs_pin_rnea_loop`` (engine / baseline, same process), and
``max_rel_diff``: the timed variants' results against each other (the ratios compare the same computation).
"""
from __future__ import annotations

import time

import numpy as np

from biodyn.engines import ExternalWrench, build_18seg
from biodyn.results import write_json
from biodyn.trial import Wrench

__all__ = ["run", "measure_engine"]


def _best(fn, repeats: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def measure_engine(*, n_frames: int = 600, repeats: int = 5, seed: int = 0) -> dict:
    """Per-frame times [µs] and ratios against a bare ``pin.rnea`` loop (see the module docstring).

    Parameters
    ----------
    n_frames : int, keyword-only
        Random states (N) per timed loop.
    repeats : int, keyword-only
        Best of this many runs of each loop.
    seed : int, keyword-only
        Seed of the random states and loads.

    Returns
    -------
    dict
        ``per_frame_us``, ``single_call_us``, ``ratio_<variant>_vs_pin_rnea_loop`` and ``max_rel_diff`` (batch vs
        per-frame results of the same frames).
    """
    import pinocchio as pin

    eng = build_18seg(height_m=1.82, mass_kg=85.0)
    rng = np.random.default_rng(seed)
    N = n_frames
    Q = np.array([eng.random_configuration(rng) for _ in range(N)])
    V, A = rng.normal(size=(N, eng.nv)), rng.normal(size=(N, eng.nv))
    t = np.arange(N) * 0.01
    plates = [Wrench(t, rng.normal(size=(N, 3)) * 300, rng.normal(size=(N, 3)), rng.normal(size=(N, 3)),
                     applied_to=b) for b in ("hindfoot_r", "hindfoot_l")]
    model, data = eng.model, eng.model.createData()

    def loads(n):
        return [ExternalWrench(w.applied_to, w.force[n], w.moment[n], w.point[n]) for w in plates]

    def rnea_loop():  # the bare baseline: nothing but the calls
        for n in range(N):
            pin.rnea(model, data, Q[n], V[n], A[n])

    def id_loop_plates():
        for n in range(N):
            eng.inverse_dynamics(Q[n], V[n], A[n], external=loads(n))

    def rel(x, ref):
        return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))

    rnea_ref = np.array([pin.rnea(model, data, Q[n], V[n], A[n]) for n in range(N)])
    loop_ref = np.array([eng.inverse_dynamics(Q[n], V[n], A[n], external=loads(n)) for n in range(N)])
    agreement = {"batch_id_vs_pin_rnea_loop": rel(eng.inverse_dynamics_batch(Q, V, A), rnea_ref),
                 "batch_id_two_plates_vs_loop_id_two_plates": rel(eng.inverse_dynamics_batch(Q, V, A, external=plates),
                                                                  loop_ref)}

    per = {
        "pin_rnea_loop": _best(rnea_loop, repeats) / N,
        "batch_id": _best(lambda: eng.inverse_dynamics_batch(Q, V, A), repeats) / N,
        "batch_id_two_plates": _best(lambda: eng.inverse_dynamics_batch(Q, V, A, external=plates), repeats) / N,
        "loop_id_two_plates": _best(id_loop_plates, repeats) / N,
    }
    q, v, a = Q[0], V[0], A[0]
    tau = eng.inverse_dynamics(q, v, a)
    k = 200
    single = {
        "mass_matrix": _best(lambda: [eng.mass_matrix(q) for _ in range(k)], repeats) / k,
        "forward_dynamics": _best(lambda: [eng.forward_dynamics(q, v, tau) for _ in range(k)], repeats) / k,
        "rnea_derivatives": _best(lambda: [eng.rnea_derivatives(q, v, a) for _ in range(k)], repeats) / k,
        "aba_derivatives": _best(lambda: [eng.aba_derivatives(q, v, tau) for _ in range(k)], repeats) / k,
    }
    base = per["pin_rnea_loop"]
    return {
        "model": "segments18 (57 DOF)",
        "n_frames": N,
        "per_frame_us": {k_: v_ * 1e6 for k_, v_ in per.items()},
        "single_call_us": {k_: v_ * 1e6 for k_, v_ in single.items()},
        "max_rel_diff": agreement,
        **{f"ratio_{k_}_vs_pin_rnea_loop": v_ / base for k_, v_ in per.items() if k_ != "pin_rnea_loop"},
    }


def run(*, json_path, quiet: bool = False) -> dict:
    """Measure, print and write the figures to ``json_path``."""
    res = measure_engine()
    write_json(json_path, res)
    if not quiet:
        pf = res["per_frame_us"]
        print(f"per frame [us]: bare pin.rnea loop {pf['pin_rnea_loop']:.2f}, batch ID {pf['batch_id']:.2f} "
              f"(x{res['ratio_batch_id_vs_pin_rnea_loop']:.2f}), batch ID + 2 plates {pf['batch_id_two_plates']:.2f} "
              f"(x{res['ratio_batch_id_two_plates_vs_pin_rnea_loop']:.2f}), per-frame ID + 2 plates "
              f"{pf['loop_id_two_plates']:.2f} (x{res['ratio_loop_id_two_plates_vs_pin_rnea_loop']:.2f}) "
              f"-> {json_path}")
    return res
