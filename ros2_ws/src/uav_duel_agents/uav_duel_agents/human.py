"""A person flies a UAV: a Twist command stream plus a fire command -> the UAV's discrete action each step.

Pure (no ROS): the agent node's policy ``human`` (docs/play.md) feeds it the commands it hears on the UAV's
``uav/<name>/cmd_vel`` (geometry_msgs/Twist) and ``uav/<name>/fire`` (std_msgs/Bool) topics and asks it
for the action of every state it answers, so the person's commands enter the same authenticated action
link as any agent's (the agent holds the UAV's key and tags the action).

The mapping (`twist_action`, the table of docs/play.md), with ``deadband`` the smallest magnitude that
counts:

==================================  =====================  =======================================
command                              action                 teleop_twist_keyboard key / arrow key
==================================  =====================  =======================================
angular.z > +deadband                TURN_LEFT (yaw +)      j / left arrow
angular.z < -deadband                TURN_RIGHT (yaw -)     l / right arrow
else linear.x > +deadband            ACCELERATE             i / up arrow
else linear.x < -deadband            DECELERATE             , / down arrow
else                                 HOLD                   k (all zero)
linear.z > +deadband, or Bool true   FIRE (once)            t / space
==================================  =====================  =======================================

Turning wins over a speed change (one action per step: the arena has no "turn and accelerate").

Timing rules (`HumanPilot`):

* **The latest command wins**: each Twist replaces the one before, whatever it says (a zero Twist is HOLD).
* **Freshness**: a Twist steers for ``timeout_s`` seconds after it arrived, then the UAV holds (a person who
  lets go of the keys, or a controller that stopped, must not leave the UAV turning for ever). Publishers
  that repeat their command (the Foxglove Teleop panel at its publish rate, teleop_twist_keyboard on key
  repeat) keep it fresh.
* **Fire is an event**, not a level: a press (Bool true, or a Twist with linear.z up) fires once, at the
  first step at which the weapon is ready (cooldown 0), if that comes within ``timeout_s`` of the press;
  else the press lapses. FIRE takes that step instead of the Twist's action. A Bool false is no press.
* **A shot is confirmed by the arena**, not assumed: the press stays until a state shows the weapon cooling
  after a FIRE answer (cooldown starts on every shot). A FIRE answer that never took effect (refused as
  late, defaulted, or replaced by a newer answer) is answered again at the next ready step while the press
  is fresh, so a press is lost only by lapsing.
* A command with a non-finite value is refused (counted), and changes nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from uav_duel_sim.core.params import Action

DEFAULT_TIMEOUT_S = 0.5
DEFAULT_DEADBAND = 0.1


def twist_action(linear_x: float, angular_z: float, deadband: float = DEFAULT_DEADBAND) -> Action:
    """The steering action of a Twist (the table above): turn first, else speed, else HOLD."""
    if angular_z > deadband:
        return Action.TURN_LEFT
    if angular_z < -deadband:
        return Action.TURN_RIGHT
    if linear_x > deadband:
        return Action.ACCELERATE
    if linear_x < -deadband:
        return Action.DECELERATE
    return Action.HOLD


@dataclass
class HumanPilot:
    """The person's latest commands and the action they ask for at a given time (seconds, monotonic)."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    deadband: float = DEFAULT_DEADBAND
    _steer: Action = Action.HOLD
    _steer_at: float = -math.inf
    _fire_at: float = -math.inf
    _fire_sent: bool = False  # FIRE was answered for the pending press; a cooling state confirms the shot
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(("twists", "fires", "refused", "fired", "lapsed"), 0)
    )

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise ValueError(f"timeout_s {self.timeout_s!r}: must be a finite number > 0")
        if not (self.deadband >= 0 and math.isfinite(self.deadband)):
            raise ValueError(f"deadband {self.deadband!r}: must be a finite number >= 0")

    def on_twist(self, linear_x: float, angular_z: float, linear_z: float, now: float) -> bool:
        """A Twist arrived (its linear.x, angular.z, linear.z); False if refused (a non-finite value)."""
        if not all(math.isfinite(v) for v in (linear_x, angular_z, linear_z)):
            self.counts["refused"] += 1
            return False
        self.counts["twists"] += 1
        self._steer, self._steer_at = twist_action(linear_x, angular_z, self.deadband), now
        if linear_z > self.deadband:
            self._press(now)
        return True

    def on_fire(self, pressed: bool, now: float) -> None:
        """A fire command arrived (std_msgs/Bool.data); only true presses."""
        if pressed:
            self._press(now)

    def _press(self, now: float) -> None:
        self.counts["fires"] += 1
        if self._fire_at == -math.inf:  # a press while one is pending renews it (no second shot)
            self._fire_sent = False
        self._fire_at = now

    @property
    def fire_pending(self) -> bool:
        """A press that has not fired (nor lapsed) yet."""
        return self._fire_at > -math.inf

    def action(self, now: float, cooldown: int = 0) -> Action:
        """The action for the step being answered at `now`, with the UAV's weapon `cooldown` (steps).

        Called again for the same step (a newer command before the arena's tick), it answers anew."""
        if self._fire_at > -math.inf:
            if self._fire_sent and cooldown > 0:  # the arena took the shot: the press is spent
                self.counts["fired"] += 1
                self._fire_at, self._fire_sent = -math.inf, False
            elif now - self._fire_at > self.timeout_s:
                self.counts["lapsed"] += 1
                self._fire_at, self._fire_sent = -math.inf, False
            elif cooldown <= 0:
                self._fire_sent = True
                return Action.FIRE
        if now - self._steer_at <= self.timeout_s:
            return self._steer
        return Action.HOLD
