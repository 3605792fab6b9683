"""How the arena is drawn: team colours and the geometry of the firing cone and range (pure, numpy only).

One definition for both pictures of the fight: the arena node's MarkerArray (RViz, Foxglove on a bag)
and the viewer's foxglove.SceneUpdate (docs/viewer.md). The cone is the set of valid shots of
docs/arena-spec.md §6: alignment at least c_min (half-angle acos(c_min)) out to the hit range r_hit.
"""

from __future__ import annotations

import math

import numpy as np

from uav_duel_sim.core.params import ArenaParams

RGB = tuple[float, float, float]
TEAM_RGB: tuple[RGB, RGB] = ((0.9, 0.15, 0.15), (0.15, 0.35, 0.95))  # TEAM_RED, TEAM_BLUE
SHOT_HIT_RGB: RGB = (1.0, 0.9, 0.1)  # a shot that hit (yellow)
SHOT_MISS_RGB: RGB = (0.6, 0.6, 0.6)  # a shot that missed (grey)
VICTIM_RGB: RGB = (1.0, 0.55, 0.0)  # a UAV that was hit (orange)
CONE_POINTS = 9  # points on the cone's arc
CIRCLE_POINTS = 25  # points on the range circle (closed: the first point again at the end)


def cone_half_angle(p: ArenaParams) -> float:
    """Half-angle of the firing cone: a shot is valid up to acos(c_min) off the heading."""
    return math.acos(max(-1.0, min(1.0, p.c_min)))


def cone_offsets(p: ArenaParams) -> list[float]:
    """The arc's angles off the heading, -half .. +half (CONE_POINTS of them)."""
    half = cone_half_angle(p)
    return [-half + 2 * half * k / (CONE_POINTS - 1) for k in range(CONE_POINTS)]


def cone_arc(p: ArenaParams, x: float, y: float, yaw: float) -> list[tuple[float, float]]:
    """The CONE_POINTS points of the cone's arc at r_hit around (x, y), from yaw - half to yaw + half.

    Plain floats: drawn a few dozen times per scene, where numpy's per-call cost would dominate.
    """
    r = p.r_hit
    return [(x + r * math.cos(yaw + d), y + r * math.sin(yaw + d)) for d in cone_offsets(p)]


def range_circle(p: ArenaParams) -> np.ndarray:
    """(CIRCLE_POINTS, 2) offsets of the circle of radius r_hit (add a UAV's position)."""
    ang = np.linspace(0.0, 2 * math.pi, CIRCLE_POINTS)
    return p.r_hit * np.stack([np.cos(ang), np.sin(ang)], axis=1)
