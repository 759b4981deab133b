"""``biodyn demo --out DIR``: the whole pipeline on a synthetic trial biodyn makes itself (no external data).

Writes ``DIR/trial/`` (``arm_swing.trc`` markers in mm at 100 Hz, ``arm_swing_grf.mot`` plate at 500 Hz,
``arm_swing_truth.mot`` the true angles and moments), ``DIR/setup.toml`` (the set-up, a starting point for a
user's own trial), then runs :func:`biodyn.pipeline.run_pipeline` into ``DIR/results.json`` and
``DIR/report.html``. Everything is seeded: the same command writes the same results.json, byte for byte.
"""
from __future__ import annotations

from pathlib import Path

from biodyn.pipeline import PipelineConfig, load_config, run_pipeline, write_config
from biodyn.synthetic import write_synthetic_trial

__all__ = ["write_demo_setup", "run_demo"]


def write_demo_setup(out, /, *, duration_s: float = 3.0, seed: int = 20021, **changes) -> Path:
    """Write the synthetic trial and its set-up file into ``out``; return the set-up path.

    Parameters
    ----------
    out : str or Path
        Directory (created).
    duration_s : float, keyword-only
        Trial length [s].
    seed : int, keyword-only
        Seed of the simulated measurement errors.
    **changes : dict
        Set-up sections to change, e.g. ``tracking={"enabled": False}`` (see :meth:`PipelineConfig.replace`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = write_synthetic_trial(out / "trial", duration_s=duration_s, seed=seed)
    rel = {k: p.relative_to(out).as_posix() for k, p in paths.items()}
    cfg = PipelineConfig().replace(trial={"markers": rel["markers"], "forces": rel["forces"], "truth": rel["truth"]},
                                   subject={"name": "synthetic arm swings"},
                                   report={"title": "biodyn demo — synthetic arm swings (Cahouët et al. 2002 task)"})
    if changes:
        cfg = cfg.replace(**changes)
    return write_config(cfg, out / "setup.toml")


def run_demo(*, out, quiet: bool = False):
    """Generate the synthetic trial, write ``out/setup.toml`` and run the pipeline on it.

    Parameters
    ----------
    out : str or Path, keyword-only
        Output directory: ``trial/``, ``setup.toml``, ``results.json``, ``report.html``.
    quiet : bool, keyword-only
        No progress output.

    Returns
    -------
    biodyn.pipeline.PipelineResult
    """
    setup = write_demo_setup(out)
    return run_pipeline(load_config(setup), out=Path(out), quiet=quiet)
