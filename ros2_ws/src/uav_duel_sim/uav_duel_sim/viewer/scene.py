"""The viewer's picture of one arena: frames, the shots they reveal, and the foxglove.SceneUpdate (no rclpy).

A frame is one arena at one step as the arena published it. Shots and hits are read from consecutive
frames alone (the arena publishes no shot events; the actions would show only agent-flown UAVs):

* a shot restarts the shooter's cooldown at t_cool (``cooldown_starts_on: shot``), and the cooldown only
  counts down otherwise, so ``cooldown == t_cool`` says the UAV shot in the step that produced the frame;
* a rise of a UAV's ``hits`` counter says its shot hit, a rise of ``times_hit`` marks the victim.

What the states cannot tell: a miss with ``cooldown_starts_on: hit`` or ``t_cool: 0`` leaves no trace (only
hits are drawn then), and shots in steps the viewer did not receive are not drawn.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from foxglove.messages import (
    ArrowPrimitive,
    Color,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from uav_duel_sim import drawing
from uav_duel_sim.core.params import ArenaParams

FRAME_ID = "arena"  # the frame of ArenaState's header and of the arena's markers
UAV_LENGTH = 0.08  # arrow length in arena lengths (the arena is 2 x half_size wide)
MAX_EVENTS = 24  # shots / hits drawn at most per scene (the newest): bounds its size and cost


@dataclass
class ArenaFrame:
    """One arena at one step, in arena order (red first): what a state message says about it."""

    episode: int
    step: int
    t_max: int
    # One value per UAV each (plain sequences: a frame is made for every state, numpy would cost more)
    x: Sequence[float]
    y: Sequence[float]
    yaw: Sequence[float]
    speed: Sequence[float]
    cooldown: Sequence[int]
    returns: Sequence[float]  # NaN where the message has none (ArenaStateBatch)
    hits: Sequence[int]  # so far in the episode
    times_hit: Sequence[int]  # so far in the episode

    @classmethod
    def from_fields(cls, v: Sequence[Any]) -> ArenaFrame:
        """From cdr.ArenaStateDecoder.decode_fields' flat tuple (3 + 8 values per UAV)."""
        return cls(v[0], v[1], v[2], v[3::8], v[4::8], v[5::8], v[6::8], v[7::8], v[8::8], v[9::8], v[10::8])


@dataclass(frozen=True)
class Shot:
    """A shot seen in a frame: shooter, its pose then, hit or miss."""

    episode: int
    step: int
    shooter: int
    x: float
    y: float
    yaw: float
    hit: bool


@dataclass(frozen=True)
class Victim:
    """A UAV hit in a frame, where it was."""

    episode: int
    step: int
    uav: int
    x: float
    y: float


def events_between(
    prev: ArenaFrame | None, cur: ArenaFrame, p: ArenaParams
) -> tuple[list[Shot], list[Victim]]:
    """The shots and hits of the step that produced `cur` (see the module docstring for the rules).

    Hits need the frame before in the same episode (counters are per episode); with a gap the hits of the
    missing steps are drawn at `cur`'s positions, which is where the viewer last saw the UAVs.
    """
    if cur.step == 0:
        return [], []
    same = prev is not None and prev.episode == cur.episode and prev.step < cur.step
    cool = p.t_cool if p.cooldown_starts_on == "shot" and p.t_cool > 0 else -1  # -1: no cooldown tells
    if (not same or (cur.hits == prev.hits and cur.times_hit == prev.times_hit)) and cool not in cur.cooldown:
        return [], []  # the common step: nothing happened (tuple compares, no loop)
    shots, victims = [], []
    for i in range(len(cur.x)):
        hit = same and cur.hits[i] > prev.hits[i]
        if hit or cur.cooldown[i] == cool:
            shots.append(Shot(cur.episode, cur.step, i, cur.x[i], cur.y[i], cur.yaw[i], hit))
        if same and cur.times_hit[i] > prev.times_hit[i]:
            victims.append(Victim(cur.episode, cur.step, i, cur.x[i], cur.y[i]))
    return shots, victims


def _number(x: float) -> str:
    """A return as the metadata shows it; NaN = not in the message (ArenaStateBatch has no returns)."""
    return f"{x:.3f}" if math.isfinite(x) else "n/a"


def _color(rgb: drawing.RGB, a: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _point(x: float, y: float, z: float = 0.0) -> Point3:
    return Point3(x=x, y=y, z=z)


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> Pose:
    q = Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=q)


class SceneBuilder:
    """foxglove.SceneUpdate of one arena (frame "arena", z = 0 plane, x right, y up).

    Entities, each replaced by id at every update: ``bounds`` (the arena square and, faint, the
    boundary-penalty square at s_safe), ``uav/<name>`` (an arrow in the team's colour from the UAV's
    position along its heading, its name above it; metadata: speed, cooldown, hits, times hit, return), ``shots`` (the firing cone of each recent shot: c_min alignment out to r_hit,
    yellow if it hit, grey if it missed), ``hits`` (orange spheres on the UAVs hit), ``info`` (episode,
    step, team hits; metadata: episode, step).
    """

    def __init__(self, p: ArenaParams, names: list[str], label: str = "") -> None:
        self.p, self.names, self.label = p, list(names), label
        s, b = p.half_size, p.boundary_limit
        self._bounds = SceneEntity(
            frame_id=FRAME_ID,
            id="bounds",
            lines=[
                LinePrimitive(
                    type=LinePrimitiveLineType.LineLoop,
                    points=[_point(x, y) for x, y in ((-s, -s), (s, -s), (s, s), (-s, s))],
                    thickness=2.0,
                    scale_invariant=True,
                    color=_color((0.8, 0.8, 0.8)),
                ),
                LinePrimitive(
                    type=LinePrimitiveLineType.LineLoop,
                    points=[_point(x, y) for x, y in ((-b, -b), (b, -b), (b, b), (-b, b))],
                    thickness=1.0,
                    scale_invariant=True,
                    color=_color((0.8, 0.8, 0.8), 0.35),
                ),
            ],
        )
        self._team = [_color(drawing.TEAM_RGB[0 if i < p.n_red else 1]) for i in range(len(names))]
        self._fresh = True  # the first update clears what an earlier arena (or run) left in the panel

    def restart(self) -> None:
        """The next update clears the panel first (the drawn arena changed)."""
        self._fresh = True

    def _cone(self, shot: Shot) -> tuple[TriangleListPrimitive, LinePrimitive]:
        rgb = drawing.SHOT_HIT_RGB if shot.hit else drawing.SHOT_MISS_RGB
        arc = [_point(x, y) for x, y in drawing.cone_arc(self.p, shot.x, shot.y, shot.yaw)]
        apex = _point(shot.x, shot.y)
        fan = [q for a, b in itertools.pairwise(arc) for q in (apex, a, b)]
        return (
            TriangleListPrimitive(points=fan, color=_color(rgb, 0.3)),
            LinePrimitive(
                type=LinePrimitiveLineType.LineLoop,
                points=[apex, *arc],
                thickness=1.5,
                scale_invariant=True,
                color=_color(rgb, 0.9),
            ),
        )

    def build(
        self, frame: ArenaFrame, shots: list[Shot], victims: list[Victim], stamp_ns: int
    ) -> SceneUpdate:
        """The scene of `frame`, with the given shots and hits (the caller decides which are still shown)."""
        stamp = Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)

        def entity(eid: str, **primitives: object) -> SceneEntity:
            return SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id=eid, **primitives)  # type: ignore[arg-type]

        entities = [self._bounds]
        for i, name in enumerate(self.names):
            x, y, psi, color = frame.x[i], frame.y[i], frame.yaw[i], self._team[i]
            entities.append(
                entity(
                    f"uav/{name}",
                    metadata=[
                        KeyValuePair(key="speed", value=f"{frame.speed[i]:.3f}"),
                        KeyValuePair(key="cooldown", value=str(int(frame.cooldown[i]))),
                        KeyValuePair(key="hits", value=str(int(frame.hits[i]))),
                        KeyValuePair(key="times_hit", value=str(int(frame.times_hit[i]))),
                        KeyValuePair(key="return", value=_number(frame.returns[i])),
                    ],
                    arrows=[
                        ArrowPrimitive(
                            pose=_pose(x, y, psi),  # the arrow starts at the UAV, as the arena's markers do
                            shaft_length=0.6 * UAV_LENGTH,
                            shaft_diameter=0.25 * UAV_LENGTH,
                            head_length=0.4 * UAV_LENGTH,
                            head_diameter=0.6 * UAV_LENGTH,
                            color=color,
                        )
                    ],
                    texts=[
                        TextPrimitive(
                            pose=_pose(x, y + 0.7 * UAV_LENGTH, z=0.01),
                            billboard=True,
                            font_size=14.0,
                            scale_invariant=True,
                            color=color,
                            text=name,
                        )
                    ],
                )
            )
        fans, outlines = [], []
        for shot in shots:
            fan, outline = self._cone(shot)
            fans.append(fan)
            outlines.append(outline)
        entities.append(entity("shots", triangles=fans, lines=outlines))
        size = Vector3(x=0.6 * UAV_LENGTH, y=0.6 * UAV_LENGTH, z=0.6 * UAV_LENGTH)
        hit_color = _color(drawing.VICTIM_RGB, 0.85)
        spheres = [SpherePrimitive(pose=_pose(v.x, v.y), size=size, color=hit_color) for v in victims]
        entities.append(entity("hits", spheres=spheres))
        n_red = self.p.n_red
        red_hits, blue_hits = sum(frame.hits[:n_red]), sum(frame.hits[n_red:])
        text = (
            f"{self.label + '  ' if self.label else ''}episode {frame.episode}  step {frame.step}/{frame.t_max}"
            f"  hits red {red_hits} blue {blue_hits}"
        )
        s = self.p.half_size
        entities.append(
            entity(
                "info",
                metadata=[
                    KeyValuePair(key="episode", value=str(frame.episode)),
                    KeyValuePair(key="step", value=str(frame.step)),
                ],
                texts=[
                    TextPrimitive(
                        pose=_pose(-s, s + 0.08, z=0.01),
                        billboard=True,
                        font_size=14.0,
                        scale_invariant=True,
                        color=_color((0.9, 0.9, 0.9)),
                        text=text,
                    )
                ],
            )
        )
        deletions = []
        if self._fresh:
            deletions = [SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.All)]
            self._fresh = False
        return SceneUpdate(deletions=deletions, entities=entities)


class SceneTrack:
    """One arena's frames in, its SceneUpdates out: the live viewer and the bag tool share this.

    `add` takes every frame the caller has (the events of a step are only in the frame it produced);
    `scene` draws the newest frame with the shots and hits of the last `linger_s` seconds of the
    caller's clock (wall time live, log time from a bag) that belong to the frame's episode.
    """

    def __init__(self, p: ArenaParams, label: str = "", linger_s: float = 0.5) -> None:
        self.label, self.linger_ns = label, int(linger_s * 1e9)
        self.set_params(p)

    def set_params(self, p: ArenaParams) -> None:
        self.p = p
        self.builder = SceneBuilder(p, p.names, self.label)
        self.reset()

    def reset(self) -> None:
        """Forget what was seen: the next scene clears the panel and starts afresh."""
        self.prev: ArenaFrame | None = None
        self.latest: ArenaFrame | None = None
        self.dirty = False
        self.shots: deque[tuple[int, Shot]] = deque(maxlen=MAX_EVENTS)
        self.victims: deque[tuple[int, Victim]] = deque(maxlen=MAX_EVENTS)
        self.builder.restart()

    def pause(self) -> None:
        """Frames were missed on purpose (nobody watched): the next one has no predecessor."""
        self.prev = None

    def add(self, frame: ArenaFrame, t_ns: int) -> None:
        shots, victims = events_between(self.prev, frame, self.p)
        self.shots.extend((t_ns, s) for s in shots)
        self.victims.extend((t_ns, v) for v in victims)
        self.prev = self.latest = frame
        self.dirty = True

    def scene(self, t_ns: int, stamp_ns: int | None = None) -> SceneUpdate | None:
        """The scene of the newest frame, or None if no frame came since the last one."""
        frame = self.latest
        if frame is None or not self.dirty:
            return None
        self.dirty = False
        since = t_ns - self.linger_ns
        shots = [s for t, s in self.shots if t >= since and s.episode == frame.episode]
        victims = [v for t, v in self.victims if t >= since and v.episode == frame.episode]
        return self.builder.build(frame, shots, victims, t_ns if stamp_ns is None else stamp_ns)
