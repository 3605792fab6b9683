"""The arena node's RViz picture of the fight: a visualization_msgs/MarkerArray on ``arena/markers``.

Beside drawing.py, whose colours and cone geometry it draws with (as the viewer's SceneUpdate does,
docs/viewer.md); the arena node owns one `Markers` and feeds it each published state (arena_node.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import Point
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from uav_duel_sim import drawing, ros_topics
from uav_duel_sim.core.params import ArenaParams


@dataclass(frozen=True)
class Pose:
    """Positions (N, A, 2) and yaws (N, A): what the markers read of a state."""

    pos: np.ndarray
    yaw: np.ndarray


class Markers:
    """visualization_msgs/MarkerArray of the fight (frame "arena"), at most `rate_hz` per wall second.

    Per UAV: an arrow (position and heading, team colour), its name, the circle of radius r_hit and the
    firing cone (half-angle acos(c_min) out to r_hit); shots since the last publication as lines from the
    shooter to its target (yellow: hit, grey: miss), hit UAVs as orange spheres.
    """

    def __init__(self, node: Node, p: ArenaParams, rate_hz: float) -> None:
        self._p = p
        self._period = 1.0 / rate_hz
        self._next = 0.0
        self._pub = node.create_publisher(MarkerArray, ros_topics.MARKERS_TOPIC, ros_topics.MARKERS_QOS)
        self._circle = drawing.range_circle(p)
        # (shooter x, y, target x, y, hit) of the shots since the last publication
        self._shots: list[tuple[float, float, float, float, bool]] = []
        self._listened = False  # a subscriber was matched at the last publication time

    def note_shots(self, info: Any, st: Any) -> None:
        """Remember this step's shots for the next publication (only while somebody listens)."""
        if not self._listened:
            return
        shot = info["shot"][0]
        if not shot.any():
            return
        hits, target, pos = info["hits"][0], info["target"][0], st.pos[0]
        for i in np.flatnonzero(shot):
            j = int(target[i])
            self._shots.append((*pos[i].tolist(), *pos[j].tolist(), bool(hits[i])))

    def maybe_publish(self, st: Any, stamp: Any) -> None:
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self._period
        self._listened = self._pub.get_subscription_count() > 0
        if self._listened:
            self._pub.publish(self.build(st.pos[0], st.yaw[0], stamp))
        self._shots.clear()

    def _marker(
        self, ns: str, mid: int, mtype: int, stamp: Any, rgb: tuple[float, ...], a: float = 1.0
    ) -> Marker:
        m = Marker(ns=ns, id=mid, type=mtype, action=Marker.ADD)
        m.header.frame_id = "arena"
        m.header.stamp = stamp
        m.pose.orientation.w = 1.0
        m.color = ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=a)
        return m

    def build(self, pos: np.ndarray, yaw: np.ndarray, stamp: Any) -> MarkerArray:
        p, out = self._p, []
        for i, name in enumerate(p.names):
            rgb = drawing.TEAM_RGB[0 if i < p.n_red else 1]
            x, y = float(pos[i, 0]), float(pos[i, 1])
            arrow = self._marker("uav", i, Marker.ARROW, stamp, rgb)
            arrow.pose.position.x, arrow.pose.position.y = x, y
            arrow.pose.orientation.z, arrow.pose.orientation.w = math.sin(yaw[i] / 2), math.cos(yaw[i] / 2)
            arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.1, 0.03, 0.03
            label = self._marker("label", i, Marker.TEXT_VIEW_FACING, stamp, rgb)
            label.pose.position.x, label.pose.position.y, label.pose.position.z = x, y + 0.06, 0.02
            label.scale.z, label.text = 0.05, name
            ring = self._marker("range", i, Marker.LINE_STRIP, stamp, rgb, 0.4)
            ring.scale.x = 0.004
            ring.points = [Point(x=x + cx, y=y + cy) for cx, cy in self._circle.tolist()]
            cone = self._marker("cone", i, Marker.LINE_STRIP, stamp, rgb, 0.7)
            cone.scale.x = 0.004
            edge = [Point(x=ex, y=ey) for ex, ey in drawing.cone_arc(p, x, y, float(yaw[i]))]
            cone.points = [Point(x=x, y=y), *edge, Point(x=x, y=y)]
            out += [arrow, label, ring, cone]
        shots = self._marker("shots", 0, Marker.LINE_LIST, stamp, (1.0, 1.0, 1.0))
        hits = self._marker("hits", 0, Marker.SPHERE_LIST, stamp, drawing.VICTIM_RGB, 0.8)
        shots.scale.x, hits.scale.x, hits.scale.y, hits.scale.z = 0.006, 0.06, 0.06, 0.06
        yellow = ColorRGBA(
            r=drawing.SHOT_HIT_RGB[0], g=drawing.SHOT_HIT_RGB[1], b=drawing.SHOT_HIT_RGB[2], a=1.0
        )
        grey = ColorRGBA(
            r=drawing.SHOT_MISS_RGB[0], g=drawing.SHOT_MISS_RGB[1], b=drawing.SHOT_MISS_RGB[2], a=0.8
        )
        for sx, sy, tx, ty, hit in self._shots:
            shots.points += [Point(x=sx, y=sy), Point(x=tx, y=ty)]
            shots.colors += [yellow if hit else grey] * 2
            if hit:
                hits.points.append(Point(x=tx, y=ty))
        for m in (shots, hits):
            if not m.points:
                m.action = Marker.DELETE
            out.append(m)
        return MarkerArray(markers=out)
