"""Contact spheres fitted to a trial.

The contact model of :mod:`biodyn.dynamics.contact` evaluated along the measured kinematics, against the measured ground
reactions, by bounded least squares (``scipy.optimize.least_squares``).

Per foot (the hindfoot and forefoot bodies of one side, fitted independently) the unknowns are each sphere's centre
(body frame), radius and stiffness ``E`` (log-scaled; optionally one per foot), and the foot's Hunt–Crossley
dissipation ``c``, Coulomb friction ``μ`` (= static = dynamic: no Stribeck peak is fitted), transition velocity
``v_t`` (log-scaled) — ``μ`` and ``v_t`` one per sphere with ``per_sphere_friction`` — and viscous friction ``μ_v``;
the floor (its height from the measured centres of pressure) and the belt velocity (from the foot points in
mid-stance, :func:`~biodyn.dynamics.contact.estimate_belt_velocity`) are measured, not fitted — unless
``belt_range_m_s`` is given: then one belt-speed offset, shared by both feet, is fitted with the spheres of both feet
in one problem.

Residuals at every frame, scaled by the issue's floors: the model's foot force minus the measured one,
``ΔF_x / (0.05 BW)``, ``ΔF_y / (0.10 BW)``, ``ΔF_z / (0.05 BW)`` (the fractions: ``force_scales_bw``), and where
the foot is in stance (measured ``F_y > STANCE_N``) the horizontal components of the model's moment about the
*measured* COP divided by ``0.03 m · BW`` (= ``F_y ΔCOP`` for matching forces: the COP error weighted by the load,
smooth where the model's force vanishes).

Only the frames where a foot's reaction is measured enter its fit and report (:attr:`ContactReference.measured`: from
its first to its last loaded frame — an overground foot may stand off the plates outside).

Reported (:func:`compute_contact_fit_report`): per foot, the RMS over the measured frames of each GRF component in % of
body
weight (axes as OpenSim's ground: x antero-posterior, y vertical, z medio-lateral) and the COP RMS [m] (the COP
distance in the floor plane) over the frames where the measured vertical force is at least ``COP_LOAD_BW`` (10 %) of
body weight, and over all stance frames (measured ``F_y > STANCE_N``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.dynamics.contact import (
    ContactModel,
    ContactParameters,
    ContactSphere,
    Floor,
    body_motion,
    compute_center_of_pressure,
    compute_contact_forces_batch,
    estimate_belt_velocity,
    make_foot_contact_model,
)
from biodyn.engines import build_18seg
from biodyn.errors import BiodynWarning, ConfigError, InputFileError
from biodyn.models.segments18 import lengths_from_info
from biodyn.results import write_json

__all__ = ["STANCE_N", "GAIT_FIT_OPTIONS", "SIMULATION_DISSIPATION_BOUNDS", "ContactReference",
           "ContactFit", "read_contact_reference", "fit_contact_model",
           "evaluate_contact_model", "estimate_belt_from_reference",
           "compute_foot_reactions", "compute_contact_fit_report", "write_contact_fit"]

#: Vertical force [N] above which a foot is in stance (as the gait-18seg reproduction).
STANCE_N = 20.0
#: COP errors are reported where the measured vertical force is at least this fraction of body weight: below, the
#: plate's own COP is ill-conditioned (σ_COP ≈ σ_M / F_y: 1 N·m of moment noise is 5 cm at 20 N). The RMS over all
#: stance frames (F_y > STANCE_N) is reported alongside.
COP_LOAD_BW = 0.10
#: Residual scales: fractions of body weight for (x, y, z) force errors, and the COP length [m].
_FORCE_SCALE = np.array([0.05, 0.10, 0.05])
_COP_SCALE_M = 0.03
#: Mid-stance (measured F_y above this fraction of BW) frames estimate the belt velocity.
_BELT_LOAD_BW = 0.5
#: Hunt–Crossley dissipation bounds [s/m] of a contact fit meant for forward simulation: along measured kinematics
#: ``c`` is weakly identified (the left foot's goes to the default lower bound 0.05) and an under-damped foot bounces.
SIMULATION_DISSIPATION_BOUNDS = (1.5, 5.0)
#: :func:`fit_contact_model` options of the gait layout of issue 13: the metatarsal-head spheres on the hindfoot
#: (which rolls about them in heel rise) and a toe sphere on the forefoot, one belt speed fitted for both feet within
#: ±0.1 m/s of the foot-point estimate, μ and v_t fitted per sphere (sole region), the dissipation bounded for
#: forward simulation, and the antero-posterior force residual weighted by 0.045 BW instead of the floor's 0.05.
#: Used by ``biodyn fit-contact`` (its default layout), ``biodyn reproduce contact-gait`` and ``ocp-gait``,
#: ``biodyn ocp-track``/``predict`` without ``--contact``, and ``biodyn bench track``/``ocp``.
GAIT_FIT_OPTIONS: dict[str, Any] = {"metatarsal_body": "hindfoot", "toe_sphere": True, "belt_range_m_s": 0.1,
                                    "per_sphere_friction": True, "dissipation_bounds": SIMULATION_DISSIPATION_BOUNDS,
                                    "force_scales_bw": (0.045, 0.10, 0.05)}


@dataclass(frozen=True)
class ContactReference:
    """Measured kinematics and per-foot ground reactions of one trial.

    Attributes
    ----------
    engine : PinocchioEngine
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
    v : (N, nv) ndarray
    force : dict side -> (N, 3) ndarray [N]
        Measured ground reaction on each foot (ground axes).
    cop : dict side -> (N, 3) ndarray [m]
        Measured centre of pressure on the floor (NaN where the foot carries no vertical load).
    feet : dict side -> (hindfoot body, forefoot body)
    body_weight_N : float
    floor : Floor
        Plane through the measured COPs, with the estimated belt velocity.
    belt : dict
        :func:`estimate_belt_velocity` information.
    source : str
    measured : dict side -> (N,) bool ndarray
        Frames where the foot's reaction is measured: from its first to its last loaded frame (F_y > STANCE_N).
        Outside, an overground foot may stand on the floor off the plates; those frames are left out of the fit and
        of the report (an instrumented treadmill measures every frame: the span is the whole trial). Default: all.
    """

    engine: object
    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    force: dict
    cop: dict
    feet: dict
    body_weight_N: float
    floor: Floor
    belt: dict = field(default_factory=dict)
    source: str = ""
    measured: dict = field(default_factory=dict)

    def measured_frames(self, side: str, /) -> np.ndarray:
        """(N,) bool: the frames of :attr:`measured` for ``side`` (all frames when not given)."""
        m = self.measured.get(side)
        return np.ones(self.time.size, bool) if m is None else np.asarray(m, bool)

    def decimated(self, step: int, /) -> "ContactReference":
        """Every ``step``-th frame (for quick fits)."""
        s = slice(None, None, int(step))
        return replace(self, time=self.time[s], q=self.q[s], v=self.v[s],
                       force={k: x[s] for k, x in self.force.items()}, cop={k: x[s] for k, x in self.cop.items()},
                       measured={k: x[s] for k, x in self.measured.items()})


def read_contact_reference(directory, /, *, engine=None, feet=None, spheres=None) -> ContactReference:
    """The reference of ``biodyn id --model 18seg ... --out DIR``: ``DIR/id_arrays.npz`` and ``DIR/results.json``.

    Parameters
    ----------
    directory : path
        Output folder of ``biodyn id`` (its ``id_arrays.npz`` gives ``q``, ``v`` and the measured wrenches per foot
        segment, ``results.json`` the subject's height and mass).
    engine : PinocchioEngine, optional
        Default: the 18-segment model rebuilt from ``results.json`` (``info.height_m``, ``info.mass_kg``).
    feet : dict side -> (hindfoot, forefoot), optional
        Default ``{"r": ("hindfoot_r", "forefoot_r"), "l": ("hindfoot_l", "forefoot_l")}``.
    spheres : sequence of ContactSphere, optional
        Foot points for the belt-velocity estimate; default the 18-segment model's initial spheres
        (:func:`~biodyn.dynamics.contact.make_foot_contact_model`). Another model without them: the floor is taken
        still, with a :class:`~biodyn.errors.BiodynWarning`.

    Raises
    ------
    InputFileError
        A file is missing, or it is not a Pinocchio 18-segment run and no engine is given.
    """
    folder = Path(directory)
    npz, js = folder / "id_arrays.npz", folder / "results.json"
    for f in (npz, js):
        if not f.is_file():
            raise InputFileError(f, f"not found; expected the output folder of `biodyn id --model 18seg ... --out "
                                    f"{folder}` (id_arrays.npz and results.json)")
    d = np.load(npz)
    info = json.loads(js.read_text()).get("info", {})
    mass = info.get("mass_kg")
    if engine is None:
        if str(d["model"]) != "18seg" or str(d["engine"]) != "pinocchio":
            raise InputFileError(npz, f"model {str(d['model'])!r} on engine {str(d['engine'])!r}; the contact fit "
                                      "rebuilds only the built-in 18seg model — pass engine= for another model")
        if mass is None or info.get("height_m") is None:
            raise InputFileError(js, "info.height_m / info.mass_kg missing; rerun `biodyn id --model 18seg` with "
                                     "--height and --mass")
        engine = build_18seg(height_m=float(info["height_m"]), mass_kg=float(mass),
                             **lengths_from_info(info.get("segment_lengths")))  # the run's thighs/shanks
    q, v = np.asarray(d["q"], float), np.asarray(d["v"], float)
    if q.shape[1] != engine.nq or v.shape[1] != engine.nv:
        raise InputFileError(npz, f"q is {q.shape}, v {v.shape}; the engine {engine.name!r} has nq={engine.nq}, "
                                  f"nv={engine.nv}")
    g = float(np.linalg.norm(engine.gravity))
    bw = (float(mass) if mass is not None else engine.total_mass) * g
    feet = feet or {"r": ("hindfoot_r", "forefoot_r"), "l": ("hindfoot_l", "forefoot_l")}
    applied = [str(x) for x in d["wrench_applied_to"]]
    WF, WM, WP = d["wrench_force"], d["wrench_moment"], d["wrench_point"]
    up = -np.asarray(engine.gravity) / g
    force, m0 = {}, {}
    heights = []
    for side, bodies in feet.items():
        idx = [i for i, b in enumerate(applied) if b in bodies]
        if not idx:
            raise InputFileError(npz, f"no measured wrench on {bodies} (wrenches on {applied}); the fit needs the "
                                      "ground reactions assigned to the feet")
        force[side] = WF[idx].sum(axis=0)
        m0[side] = sum(WM[i] + np.cross(WP[i], WF[i]) for i in idx)
        for i in idx:
            loaded = WF[i] @ up > STANCE_N
            heights.append(WP[i][loaded] @ up)
    h = np.concatenate(heights)
    if h.size == 0:
        raise InputFileError(npz, f"no frame with a vertical ground reaction above {STANCE_N} N")
    floor = Floor(normal=tuple(up), point=tuple(float(np.median(h)) * up))
    cop = {s: compute_center_of_pressure(force[s], m0[s], np.zeros(3), floor=floor)[0] for s in feet}
    for s in feet:
        cop[s][~(force[s] @ up > STANCE_N)] = np.nan
    # belt: the lowest model foot point of each foot in mid-stance (the initial spheres' centres)
    if spheres is None and getattr(engine, "spec", None) is not None and hasattr(engine.spec, "points"):
        spheres = make_foot_contact_model(engine.spec, sides=tuple(feet)).spheres
    measured = {}
    for s in feet:
        loaded_idx = np.flatnonzero(force[s] @ up > STANCE_N)
        m = np.zeros(q.shape[0], bool)
        m[loaded_idx[0]:loaded_idx[-1] + 1] = True
        measured[s] = m
    ref = ContactReference(engine, np.asarray(d["time"], float), q, v, force, cop, dict(feet), bw, floor,
                           source=str(folder), measured=measured)
    if spheres is not None:
        vel, belt = estimate_belt_from_reference(ref, spheres)
        ref = replace(ref, floor=replace(floor, velocity=tuple(vel)), belt=belt)
    else:
        import warnings

        warnings.warn(f"{folder}: no foot points to estimate a treadmill belt velocity for model {engine.name!r}; the "
                      "floor is taken still — pass spheres= (foot points) for a treadmill trial", BiodynWarning,
                      stacklevel=2)
        ref = replace(ref, belt={"method": "none (no foot points given): floor taken still"})
    return ref


def _sphere_kinematics(motion, spheres):
    """Centres (N, M, 3) and their velocities (N, M, 3) in ground."""
    c = np.stack([motion[s.body][1] + motion[s.body][0] @ np.asarray(s.center) for s in spheres], axis=1)
    cd = np.stack([motion[s.body][2][:, :3] + np.cross(motion[s.body][2][:, 3:], c[:, i])
                   for i, s in enumerate(spheres)], axis=1)
    return c, cd


def estimate_belt_from_reference(ref: ContactReference, spheres, /):
    """Belt velocity from the lowest of each foot's sphere centres in mid-stance (measured ``F_y > ½ BW``).

    Parameters
    ----------
    ref : ContactReference
    spheres : sequence of ContactSphere
        Foot points (their centres).

    Returns
    -------
    velocity : (3,) ndarray [m/s]
    info : dict
    """
    n = np.asarray(ref.floor.normal)
    bodies = sorted({s.body for s in spheres})
    motion = body_motion(ref.engine, ref.q, ref.v, bodies)
    vel, loaded = [], []
    for side, feet in ref.feet.items():
        sph = [s for s in spheres if s.body in feet]
        if not sph:
            continue
        c, cd = _sphere_kinematics(motion, sph)
        low = np.argmin(c @ n, axis=1)
        mid = ref.force[side] @ n > _BELT_LOAD_BW * ref.body_weight_N
        L = np.zeros(c.shape[:2], bool)
        L[np.arange(len(low)), low] = mid
        vel.append(cd)
        loaded.append(L)
    u, info = estimate_belt_velocity(np.concatenate(vel, axis=1), np.concatenate(loaded, axis=1), floor=ref.floor)
    info["method"] = "median velocity of the lowest foot sphere centre, measured F_y > 0.5 BW"
    info["velocity_m_s"] = u.tolist()
    return u, info


def compute_foot_reactions(contact: ContactModel, motion: dict, feet: dict, /) -> dict:
    """Model ground reaction per foot along a trajectory.

    Side -> (force (N, 3), moment (N, 3) about the ground origin), ground axes.

    Parameters
    ----------
    contact : ContactModel
    motion : dict
        :func:`~biodyn.dynamics.contact.body_motion` of the contact bodies.
    feet : dict side -> sequence of body names
    """
    r = compute_contact_forces_batch(contact, motion)
    out = {}
    bodies = np.array([s.body for s in contact.spheres])
    for side, fb in feet.items():
        sel = np.isin(bodies, fb)
        f = r["force"][:, sel]
        out[side] = (f.sum(axis=1), np.cross(r["point"][:, sel], f).sum(axis=1))
    return out


@dataclass(frozen=True)
class ContactFit:
    """A fitted contact model and how well it reproduces the measured reactions.

    Attributes
    ----------
    contact : ContactModel
    reference : ContactReference
        The trial it was fitted on.
    force : dict side -> (N, 3) ndarray [N]
        Model ground reaction per foot along the reference.
    cop : dict side -> (N, 3) ndarray [m]
        Model COP (NaN where the model's vertical force is ≤ 0).
    optimizer : dict side -> dict
        ``least_squares`` status, cost, evaluations, message.
    """

    contact: ContactModel
    reference: ContactReference
    force: dict
    cop: dict
    optimizer: dict = field(default_factory=dict)


_SHARED = ("log10_stiffness", "dissipation", "friction", "log10_transition_velocity", "viscous_friction")
_SHARED_BOUNDS = ((4.0, 8.0), (0.05, 5.0), (0.05, 1.5), (-3.0, 0.0), (0.0, 5.0))
#: the unknowns of :data:`_SHARED` that ``per_sphere_friction`` moves into each sphere's block
_FRICTION_KEYS = ("friction", "log10_transition_velocity")


def _layout(per_sphere, per_sphere_friction):
    """(keys fitted per sphere after its centre and radius, keys fitted once per foot), names of :data:`_SHARED`."""
    own = (("log10_stiffness",) if per_sphere else ()) + (_FRICTION_KEYS if per_sphere_friction else ())
    return own, tuple(k for k in _SHARED if k not in own)


def _value(p: ContactParameters, key):
    return {"log10_stiffness": np.log10(p.stiffness), "dissipation": p.dissipation, "friction": p.dynamic_friction,
            "log10_transition_velocity": np.log10(p.transition_velocity),
            "viscous_friction": p.viscous_friction}[key]


def _pack(spheres, per_sphere, per_sphere_friction=False):
    """x = per sphere (centre, radius[, log10 E][, μ, log10 v_t]), then the per-foot keys of :func:`_layout`."""
    own, shared = _layout(per_sphere, per_sphere_friction)
    x = [v for s in spheres for v in (*s.center, s.radius, *(_value(s.parameters, k) for k in own))]
    x += [_value(spheres[0].parameters, k) for k in shared]
    return np.array(x, float)


def _bounds_of(key, dissipation_bounds=None):
    if key == "dissipation" and dissipation_bounds is not None:
        return float(dissipation_bounds[0]), float(dissipation_bounds[1])
    return _SHARED_BOUNDS[_SHARED.index(key)]


def _unpack(x, template, per_sphere, per_sphere_friction=False):
    own, shared = _layout(per_sphere, per_sphere_friction)
    m = len(template)
    k = 4 + len(own)
    foot = dict(zip(shared, x[k * m:]))
    out = []
    for i, s in enumerate(template):
        v = foot | dict(zip(own, x[k * i + 4:k * i + k]))
        par = replace(template[0].parameters, stiffness=float(10 ** v["log10_stiffness"]),
                      dissipation=float(v["dissipation"]), static_friction=float(v["friction"]),
                      dynamic_friction=float(v["friction"]),
                      transition_velocity=float(10 ** v["log10_transition_velocity"]),
                      viscous_friction=float(v["viscous_friction"]))
        out.append(ContactSphere(s.name, s.body, tuple(x[k * i:k * i + 3]), float(x[k * i + 3]), par))
    return tuple(out)


def _initial_heights(ref, motion, spheres, stance, n):
    """Shift each sphere along its body's y axis to 4 mm into the floor.

    The depth is taken at the 20th percentile of its stance heights (spheres that never reach the floor give no
    gradient).
    """
    c, _ = _sphere_kinematics(motion, spheres)
    out = []
    floor_h = float(np.asarray(ref.floor.point) @ n)
    for i, s in enumerate(spheres):
        h = np.percentile(c[stance, i] @ n, 20)
        target = floor_h + s.radius - 0.004
        R = motion[s.body][0][stance]
        dy = float(np.median(R[:, :, 1] @ n))  # height change per metre along the body y axis
        cen = np.array(s.center)
        cen[1] += (target - h) / (dy if abs(dy) > 0.3 else 1.0)
        out.append(replace(s, center=tuple(cen)))
    return tuple(out)


def fit_contact_model(ref: ContactReference, /, *, initial: ContactModel | None = None,
                      parameters: ContactParameters = ContactParameters(stiffness=2e6, dissipation=1.0,
                                                                        static_friction=0.8, dynamic_friction=0.8,
                                                                        viscous_friction=0.5,
                                                                        transition_velocity=0.05),
                      centre_range_m=(0.06, 0.03, 0.04), radius_bounds_m=(0.01, 0.06), max_nfev: int = 400,
                      friction_law: str = "smooth", per_sphere_stiffness: bool = True,
                      dissipation_bounds: tuple | None = None, belt_range_m_s: float = 0.0,
                      stribeck: bool = False, metatarsal_body: str = "forefoot",
                      toe_sphere: bool = False, per_sphere_friction: bool = False,
                      force_scales_bw=tuple(_FORCE_SCALE)) -> ContactFit:
    """Fit sphere centres, radii, stiffness, damping and friction to the trial (module docstring).

    Parameters
    ----------
    ref : ContactReference
    initial : ContactModel, optional
        Spheres to start from (default :func:`make_foot_contact_model` with ``parameters``); their centres are first
        shifted to touch the floor in stance.
    parameters : ContactParameters
        Starting material and the fixed smoothing constants (``constant_contact_force``, ``hertz_smoothing``,
        ``hunt_crossley_smoothing``).
    centre_range_m : (3,) floats
        Bounds of each centre: the start ± these, body axes [m].
    radius_bounds_m : (2,) floats
    max_nfev : int
        Per foot.
    friction_law : {"smooth", "opensim"}
    per_sphere_stiffness : bool
        Fit one stiffness per sphere (default; else one per foot). On subject01_walk1 per sphere lowers the vertical
        RMS from 6.96 / 9.73 to 5.19 / 8.66 % BW (right / left).
    dissipation_bounds : (2,) floats, optional
        Bounds of the Hunt–Crossley ``c`` [s/m] (default 0.05–5). Along measured kinematics the indentation rate is
        mostly noise and ``c`` is weakly identified; a forward simulation needs enough damping not to bounce
        (``biodyn reproduce contact-gait`` fits with 1.5–5).

    belt_range_m_s : float
        When positive, the belt speed is fitted too: one offset ``Δu`` [m/s] along the measured belt direction
        (along x when the floor is still), shared by both feet, within ± this of the measured velocity
        (:func:`estimate_belt_from_reference`); both feet are then fitted in one least-squares problem and the
        returned model's floor (and ``ContactFit.reference.floor``) carries the fitted belt velocity.
        0 (default): the measured belt velocity, each foot fitted on its own.
    stribeck : bool
        Also fit the Stribeck excess ``μ_s − μ_d`` (0–1, per foot); default ``μ_s = μ_d`` (Coulomb).

    metatarsal_body : {"forefoot", "hindfoot"}
        Without ``initial``: the body of the metatarsal-head spheres
        (:func:`~biodyn.dynamics.contact.make_foot_contact_model`). In heel rise the hindfoot (which holds the
        metatarsals) rolls about the metatarsal heads while the forefoot frame turns about the MTP centre above
        them: on subject01_walk1 the forefoot's sole point there slides forward on the belt in push-off, the
        hindfoot's backwards — the direction a friction law needs for a propulsive force.
    toe_sphere : bool
        Without ``initial``: add a sphere under the toes.
    per_sphere_friction : bool
        Fit the Coulomb coefficient ``μ`` and the transition velocity ``v_t`` of each sphere (the sole regions
        under the heel, the mid-foot, the metatarsal heads and the toes), within the same bounds as the per-foot
        values (``μ`` 0.05–1.5, ``v_t`` 1 mm/s – 1 m/s); ``c`` and ``μ_v`` stay one per foot. Default: one ``μ``,
        ``v_t`` per foot.
    force_scales_bw : (3,) floats
        Fractions of body weight dividing the force residuals ``(ΔF_x, ΔF_y, ΔF_z)`` (module docstring); default the
        issue's floors (0.05, 0.10, 0.05). A smaller value weighs that component more.

    Returns
    -------
    ContactFit
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    fscale = np.asarray(force_scales_bw, float)
    if fscale.shape != (3,) or not np.all(fscale > 0):
        raise ConfigError(f"fit_contact_model: force_scales_bw must be three positive fractions of body weight "
                          f"(x, y, z); got {force_scales_bw!r}")
    eng = ref.engine
    n = np.asarray(ref.floor.normal)
    if initial is None:
        if not hasattr(eng, "spec"):
            raise ConfigError("fit_contact_model: give initial= spheres for a model without an 18-segment spec")
        initial = make_foot_contact_model(eng.spec, sides=tuple(ref.feet), parameters=parameters,
                                          friction_law=friction_law, metatarsal_body=metatarsal_body,
                                          toe_sphere=toe_sphere)
    bodies = sorted({s.body for s in initial.spheres})
    motion = body_motion(eng, ref.q, ref.v, bodies)
    bw = ref.body_weight_N
    u0 = np.asarray(ref.floor.velocity, float)
    speed = float(np.linalg.norm(u0))
    belt_dir = u0 / speed if speed > 1e-6 else np.array([1.0, 0.0, 0.0]) - n[0] * n
    belt_dir = belt_dir / np.linalg.norm(belt_dir)

    def floor_at(du):
        return replace(ref.floor, velocity=tuple(u0 + du * belt_dir))

    def unpack(x, sph):
        if not stribeck:
            return _unpack(x, sph, per_sphere_stiffness, per_sphere_friction)
        return tuple(replace(s, parameters=replace(s.parameters, static_friction=s.parameters.dynamic_friction
                                                   + float(x[-1])))
                     for s in _unpack(x[:-1], sph, per_sphere_stiffness, per_sphere_friction))

    blocks = []
    for side, feet in ref.feet.items():
        sph = tuple(s for s in initial.spheres if s.body in feet)
        if not sph:
            raise ConfigError(f"fit_contact_model: no initial sphere on {feet}")
        meas = ref.measured_frames(side)
        Fm = ref.force[side][meas]
        stance = Fm @ n > STANCE_N
        sub = {b: tuple(x[meas] for x in motion[b]) for b in feet if b in motion}
        sph = _initial_heights(ref, sub, sph, stance, n)
        x0 = np.append(_pack(sph, per_sphere_stiffness, per_sphere_friction), [0.1] * stribeck)
        own, shared = _layout(per_sphere_stiffness, per_sphere_friction)
        rng = np.asarray(centre_range_m, float)
        lo_list: list[float] = []
        hi_list: list[float] = []
        for s in sph:
            lo_list += [*(np.array(s.center) - rng), radius_bounds_m[0]] + [_bounds_of(k)[0] for k in own]
            hi_list += [*(np.array(s.center) + rng), radius_bounds_m[1]] + [_bounds_of(k)[1] for k in own]
        lo_list += [_bounds_of(k, dissipation_bounds)[0] for k in shared]
        hi_list += [_bounds_of(k, dissipation_bounds)[1] for k in shared]
        lo_list += [0.0] * stribeck
        hi_list += [1.0] * stribeck
        lo, hi = np.array(lo_list), np.array(hi_list)
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        cop_m = np.where(stance[:, None], ref.cop[side][meas], 0.0)

        def residuals(x, floor, sub=sub, sph=sph, Fm=Fm, stance=stance, cop_m=cop_m, side=side, feet=feet):
            cm = ContactModel(unpack(x, sph), floor=floor, friction_law=friction_law)
            F, M0 = compute_foot_reactions(cm, sub, {side: feet})[side]
            rF = (F - Fm) / (fscale * bw)
            Mc = M0 - np.cross(cop_m, F)  # model moment about the measured COP
            Mh = Mc - np.outer(Mc @ n, n)
            rM = np.where(stance[:, None], Mh, 0.0) / (_COP_SCALE_M * bw)
            return np.concatenate([rF.ravel(), rM.ravel()])

        blocks.append((side, sph, x0, lo, hi, residuals, 6 * int(meas.sum())))
    fitted, opt = [], {}
    du = 0.0
    if belt_range_m_s > 0:
        sizes = [b[2].size for b in blocks]
        starts = np.concatenate([[0], np.cumsum(sizes)])
        rows = np.concatenate([[0], np.cumsum([b[6] for b in blocks])])
        x0 = np.concatenate([b[2] for b in blocks] + [[0.0]])
        lo = np.concatenate([b[3] for b in blocks] + [[-belt_range_m_s]])
        hi = np.concatenate([b[4] for b in blocks] + [[belt_range_m_s]])
        sparsity = lil_matrix((int(rows[-1]), x0.size), dtype=int)
        for i in range(len(blocks)):
            sparsity[rows[i]:rows[i + 1], starts[i]:starts[i + 1]] = 1
        sparsity[:, -1] = 1

        def joint(x):
            fl = floor_at(x[-1])
            return np.concatenate([b[5](x[starts[i]:starts[i + 1]], fl) for i, b in enumerate(blocks)])

        res = least_squares(joint, x0, bounds=(lo, hi), x_scale="jac", max_nfev=max_nfev, method="trf",
                            tr_solver="lsmr", jac_sparsity=sparsity)
        du = float(res.x[-1])
        for i, (side, sph, *_rest) in enumerate(blocks):
            fitted += list(unpack(res.x[starts[i]:starts[i + 1]], sph))
        opt["joint"] = {"status": int(res.status), "message": str(res.message), "nfev": int(res.nfev),
                        "cost": float(res.cost), "cost_initial": float(0.5 * np.sum(joint(x0) ** 2)),
                        "active_bounds": int(np.count_nonzero(res.active_mask)), "belt_offset_m_s": du}
    else:
        for side, sph, x0, lo, hi, residuals, _ in blocks:
            res = least_squares(residuals, x0, args=(ref.floor,), bounds=(lo, hi), x_scale="jac", max_nfev=max_nfev,
                                method="trf", tr_solver="lsmr")
            fitted += list(unpack(res.x, sph))
            opt[side] = {"status": int(res.status), "message": str(res.message), "nfev": int(res.nfev),
                         "cost": float(res.cost), "cost_initial": float(0.5 * np.sum(residuals(x0, ref.floor) ** 2)),
                         "active_bounds": int(np.count_nonzero(res.active_mask))}
    floor = floor_at(du)
    if belt_range_m_s > 0:
        belt = dict(ref.belt) | {"measured_velocity_m_s": u0.tolist(), "fitted_offset_m_s": du,
                                 "velocity_m_s": list(floor.velocity),
                                 "method": f"fitted with the spheres (offset within ±{belt_range_m_s} m/s of the "
                                           f"measured: {ref.belt.get('method', 'none')})"}
        ref = replace(ref, floor=floor, belt=belt)
    contact = ContactModel(tuple(fitted), floor=floor, friction_law=friction_law)
    return _make_fit(contact, ref, opt)


def _make_fit(contact, ref, opt):
    motion = body_motion(ref.engine, ref.q, ref.v, contact.bodies)
    reac = compute_foot_reactions(contact, motion, ref.feet)
    force = {s: reac[s][0] for s in ref.feet}
    cop = {s: compute_center_of_pressure(reac[s][0], reac[s][1], np.zeros(3), floor=ref.floor)[0] for s in ref.feet}
    n = np.asarray(ref.floor.normal)
    for s in ref.feet:
        cop[s][~(force[s] @ n > 0)] = np.nan
    return ContactFit(contact, ref, force, cop, opt)


def evaluate_contact_model(contact: ContactModel, ref: ContactReference, /, *,
                           keep_belt: bool = False) -> ContactFit:
    """The reactions of a given ``contact`` model along ``ref`` (e.g. a fit on a decimated trial, on the whole).

    Parameters
    ----------
    contact : ContactModel
        Its floor is replaced by ``ref.floor``.
    ref : ContactReference
    keep_belt : bool, keyword-only
        Keep the belt velocity of ``contact``'s floor (a model fitted with ``belt_range_m_s`` on this trial) instead
        of ``ref``'s measured one; the returned ``reference`` carries that floor.

    Returns
    -------
    ContactFit
    """
    if keep_belt:
        ref = replace(ref, floor=replace(ref.floor, velocity=contact.floor.velocity),
                      belt=dict(ref.belt) | {"velocity_m_s": list(contact.floor.velocity),
                                             "method": "the contact model's (fitted) belt velocity"})
    return _make_fit(contact.with_floor(ref.floor), ref, {})


def compute_contact_fit_report(fit: ContactFit, /) -> dict:
    """The fit's numbers as in the issue's ``results.json``.

    Parameters
    ----------
    fit : ContactFit

    Returns
    -------
    dict
        ``{"contact_fit": {"grf_rms_pct_bw": {side: {"x", "y", "z"}}, "cop_rms_m": {side},
        "cop_rms_m_all_stance": {side}, "cop_frames": {side}, "cop_frames_without_model_load": {side},
        "body_weight_N", "belt_velocity_m_s", "n_frames", "time_range_s", "spheres": [...], ...}}``. The sides are
        named ``right``/``left`` (``r``/``l`` feet). GRF RMS over the measured frames, per component, ×100/BW
        (``grf_rms_pct_bw_stance``: over the stance frames only, measured ``F_y > STANCE_N``); COP RMS of the
        in-plane distance over the frames with measured ``F_y ≥ COP_LOAD_BW · BW`` (``cop_rms_m``) and
        ``F_y > STANCE_N`` (``cop_rms_m_all_stance``); frames where the model carries no vertical load count with
        their distance to the nearest sphere contact point — none are left out.
    """
    ref = fit.reference
    bw = ref.body_weight_N
    n = np.asarray(ref.floor.normal)
    names = {"r": "right", "l": "left"}
    grf: dict = {}
    grf_st: dict = {}
    cop_rms: dict = {}
    cop_all: dict = {}
    n_st: dict = {}
    n_bad: dict = {}
    n_meas: dict = {}
    motion = body_motion(ref.engine, ref.q, ref.v, fit.contact.bodies)
    pts = compute_contact_forces_batch(fit.contact, motion)["point"]
    bodies = np.array([s.body for s in fit.contact.spheres])
    for s in ref.feet:
        key = names.get(s, s)
        meas = ref.measured_frames(s)
        n_meas[key] = int(meas.sum())
        e = (fit.force[s] - ref.force[s])[meas]
        grf[key] = {ax: float(100.0 * np.sqrt(np.mean(e[:, i] ** 2)) / bw) for i, ax in enumerate("xyz")}
        st = (ref.force[s] @ n > STANCE_N)[meas]
        grf_st[key] = {ax: float(100.0 * np.sqrt(np.mean(e[st, i] ** 2)) / bw) for i, ax in enumerate("xyz")}
        fy = np.where(meas, ref.force[s] @ n, 0.0)
        for thr, dest in ((COP_LOAD_BW * bw, cop_rms), (STANCE_N, cop_all)):
            stance = fy > thr
            d = fit.cop[s][stance] - ref.cop[s][stance]
            bad = ~np.isfinite(d).all(axis=1)
            if bad.any():  # no model load: distance to the nearest of the foot's contact points
                p = pts[stance][bad][:, np.isin(bodies, ref.feet[s])]
                dd = p - ref.cop[s][stance][bad][:, None]
                dd = dd - (dd @ n)[..., None] * n
                d[bad] = dd[np.arange(dd.shape[0]), np.argmin(np.linalg.norm(dd, axis=-1), axis=1)]
            d = d - np.outer(d @ n, n)
            dest[key] = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
            if dest is cop_rms:
                n_st[key] = int(stance.sum())
                n_bad[key] = int(bad.sum())
    return {"contact_fit": {
        "grf_rms_pct_bw": grf, "grf_rms_pct_bw_stance": grf_st, "cop_rms_m": cop_rms, "cop_frames": n_st,
        "cop_frames_without_model_load": n_bad,
        "cop_load_threshold_bw": COP_LOAD_BW, "cop_rms_m_all_stance": cop_all, "stance_threshold_N": STANCE_N,
        "body_weight_N": bw,
        "belt_velocity_m_s": list(ref.floor.velocity), "belt_estimate": ref.belt,
        "floor_point_m": list(ref.floor.point),
        "n_frames": int(ref.time.size), "measured_frames": n_meas,
        "time_range_s": [float(ref.time[0]), float(ref.time[-1])],
        "friction_law": fit.contact.friction_law,
        "spheres": [{"name": s.name, "body": s.body, "center_m": list(s.center), "radius_m": s.radius,
                     "stiffness": s.parameters.stiffness, "dissipation": s.parameters.dissipation,
                     "friction": s.parameters.dynamic_friction,
                     "transition_velocity": s.parameters.transition_velocity,
                     "viscous_friction": s.parameters.viscous_friction} for s in fit.contact.spheres],
        "optimizer": fit.optimizer}}


def write_contact_fit(fit: ContactFit, out, /) -> dict:
    """Write ``out/contact_model.toml`` and ``out/results.json``; returns the results dict.

    The files come from :func:`~biodyn.dynamics.contact.write_contact_model_toml` and
    :func:`compute_contact_fit_report` (with ``files``).

    Parameters
    ----------
    fit : ContactFit
    out : str or Path
        Folder (created).
    """
    from biodyn.dynamics.contact import write_contact_model_toml

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_contact_model_toml(out / "contact_model.toml", fit.contact)
    res = compute_contact_fit_report(fit)
    res["reference"] = fit.reference.source
    res["files"] = ["contact_model.toml", "results.json"]
    write_json(out / "results.json", res)
    return json.loads((out / "results.json").read_text())
