"""Which bodies of a model are the lumbar frame and the leg segments: the one place tracking and its figures ask.

Two namings are known, tried in order: the built-in 18-segment model's (``thigh``, ``shank``, ``hindfoot``,
``forefoot``) and OpenSim's gait23xx family's (``femur``, ``tibia``, ``talus``, ``calcn``, ``toes``), each with the
suffix ``_r``/``_l``. The first three of a naming are the children of the hip, knee and ankle (18-segment: the
hindfoot; gait2354: the talus, whose joint is the ankle proper; its calcaneus hangs off the subtalar joint).
"""
from __future__ import annotations

from typing import Iterable

__all__ = ["SIDES", "find_leg_segments", "find_lumbar_frame", "find_lower_limb_segments"]

SIDES = ("r", "l")
_LEG_NAMINGS = (("thigh", "shank", "hindfoot", "forefoot"), ("femur", "tibia", "talus", "calcn", "toes"))


def find_leg_segments(body_names: Iterable[str], /) -> dict[str, tuple[str, ...]]:
    """``{side: segments}``, proximal to distal, of the first known naming whose hip, knee and ankle children exist.

    Parameters
    ----------
    body_names : iterable of str
        The model's body (segment) names.

    Returns
    -------
    dict
        ``{"r": (thigh_r, shank_r, hindfoot_r, ...), "l": (...)}`` — the naming's names that are bodies, in the
        naming's order; the first three are always the children of the hip, knee and ankle. Empty when no naming
        has those three on both sides (a model biodyn does not know).
    """
    names = set(body_names)
    for naming in _LEG_NAMINGS:
        legs = {side: tuple(f"{s}_{side}" for s in naming if f"{s}_{side}" in names) for side in SIDES}
        if all(legs[side][:3] == tuple(f"{s}_{side}" for s in naming[:3]) for side in SIDES):
            return legs
    return {}


def find_lower_limb_segments(body_names: Iterable[str], /) -> tuple[str, ...]:
    """The leg segments of :func:`find_leg_segments`, right leg then left; empty for an unknown naming."""
    legs = find_leg_segments(body_names)
    return tuple(s for side in SIDES for s in legs.get(side, ()))


def find_lumbar_frame(body_names: Iterable[str], /) -> str:
    """The frame whose origin is the lumbar point: ``"torso"`` when the model has one, else its first body.

    18-segment model: the torso frame's origin is the lumbar joint centre; gait2354: its torso hangs off the
    pelvis at the back joint (L5/S1).
    """
    names = tuple(body_names)
    return "torso" if "torso" in names or not names else names[0]
