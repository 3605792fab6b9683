"""The actors' feature functions (core.features): body-frame geometry on hand-made states, no jump at
+-pi, the arena's alignment, the mirrored game, and the spec's validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_duel_sim.core.features import EGO, RAW, FeatureSpec, ego_features, feature_dim
from uav_duel_sim.core.observation import local_observations, mirror_observations
from uav_duel_sim.core.pilots import nearest_opponent_geometry


def _obs(pos: list[tuple[float, float]], yaw: float, speed: float = 0.5, me: int = 0) -> np.ndarray:
    """Observation of UAV `me` (red) in a 3v3 with the given positions (red 0-2, blue 3-5)."""
    p = np.asarray(pos, np.float64)[None]
    yaws = np.zeros((1, 6))
    yaws[0, me] = yaw
    return local_observations(p, yaws, np.full((1, 6), speed), 3)[0, me]


FAR = [(0.0, 0.0), (-0.9, -0.9), (-0.9, 0.9), (0.5, 0.5), (0.9, -0.9), (0.9, 0.9)]


def test_body_frame_offsets_range_and_bearing_on_hand_made_states() -> None:
    # Heading +x, the first opponent 0.1 ahead: forward 0.1, left 0, range 0.1, bearing (1, 0).
    pos = list(FAR)
    pos[3] = (0.1, 0.0)
    f = ego_features(_obs(pos, 0.0), 0.4, 3, 3)
    assert f.shape == (31,) and feature_dim(EGO, 3, 3) == 31
    np.testing.assert_allclose(f[:6], [0.0, 0.0, 1.0, 0.0, 0.5, 0.4], atol=1e-6)
    opp0 = f[6 + 5 * 2 : 6 + 5 * 3]  # others: 2 teammates, then the opponents in arena order
    np.testing.assert_allclose(opp0, [0.1, 0.0, 0.1, 1.0, 0.0], atol=1e-6)
    # Heading +y (yaw pi/2): the same opponent is now on the right: forward 0, left -0.1, bearing (0, -1).
    f = ego_features(_obs(pos, math.pi / 2), 0.0, 3, 3)
    np.testing.assert_allclose(f[16:21], [0.0, -0.1, 0.1, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(f[2:4], [0.0, 1.0], atol=1e-6)
    # Behind: heading -x.
    f = ego_features(_obs(pos, math.pi), 0.0, 3, 3)
    np.testing.assert_allclose(f[16:21], [-0.1, 0.0, 0.1, -1.0, 0.0], atol=1e-6)


def test_no_jump_at_plus_minus_pi_unlike_the_raw_yaw() -> None:
    eps = 1e-4
    a, b = _obs(FAR, math.pi - eps), _obs(FAR, -math.pi + eps)
    assert abs(a[-1] - b[-1]) > 6.0  # the raw observation jumps by 2 pi
    np.testing.assert_allclose(ego_features(a, 0.0, 3, 3), ego_features(b, 0.0, 3, 3), atol=1e-3)


def test_cosine_of_the_bearing_is_the_arenas_alignment_of_the_nearest_opponent() -> None:
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1, 1, (200, 6, 2))
    yaw = rng.uniform(-math.pi, math.pi, (200, 6))
    obs = local_observations(pos, yaw, np.full((200, 6), 0.5), 3)[:, 0]
    f = ego_features(obs, 0.0, 3, 3)
    per = f[:, 6:].reshape(200, 5, 5)
    opp = per[:, 2:]
    j = np.argmin(opp[..., 2], axis=1)
    dist, align, _ = nearest_opponent_geometry(obs.astype(np.float64), 2, 3)
    np.testing.assert_allclose(opp[np.arange(200), j, 2], dist, atol=1e-5)
    np.testing.assert_allclose(opp[np.arange(200), j, 3], align, atol=1e-5)


def test_the_mirrored_game_keeps_the_body_frame_and_reverses_the_order() -> None:
    rng = np.random.default_rng(1)
    pos = rng.uniform(-1, 1, (50, 6, 2))
    yaw = rng.uniform(-math.pi, math.pi, (50, 6))
    obs = local_observations(pos, yaw, rng.uniform(0, 1, (50, 6)), 3)[:, 1]
    f, fm = ego_features(obs, 0.2, 3, 3), ego_features(mirror_observations(obs, 3, 3), 0.2, 3, 3)
    np.testing.assert_allclose(fm[:, :4], -f[:, :4], atol=1e-5)  # x, y, cos, sin: turned by pi
    np.testing.assert_allclose(fm[:, 4:6], f[:, 4:6], atol=1e-6)
    per, perm = f[:, 6:].reshape(50, 5, 5), fm[:, 6:].reshape(50, 5, 5)
    np.testing.assert_allclose(perm[:, [1, 0, 4, 3, 2]], per, atol=1e-5)  # teammates and opponents reversed


def test_a_coincident_uav_has_a_zero_bearing_and_the_cooldown_is_clipped() -> None:
    pos = list(FAR)
    pos[1] = (0.0, 0.0)
    spec = FeatureSpec(EGO, 3, 3, t_cool=5)
    f = spec.apply(_obs(pos, 0.3), cooldown=9)
    assert np.isfinite(f).all() and f[5] == 1.0
    np.testing.assert_array_equal(f[6:11], 0.0)
    assert spec.apply(_obs(pos, 0.3))[5] == 0.0  # None: ready
    raw = FeatureSpec(RAW)
    np.testing.assert_array_equal(raw.apply(_obs(pos, 0.3), 3), _obs(pos, 0.3))


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"name": "polar"}, "name"),
        ({"name": EGO, "n_team": 0}, "n_team"),
        ({"name": EGO, "t_cool": -1}, "t_cool"),
        ({"name": EGO, "extra": 1}, "unknown"),
        ("ego-v1", "object"),
    ],
)
def test_bad_specs_are_refused(data: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FeatureSpec.from_dict(data)
