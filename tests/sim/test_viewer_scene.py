"""The viewer's picture without ROS: shots read from states against the core's own shot flags, and the
SceneUpdate decoded from its protobuf schema (as the Foxglove app decodes it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from uav_duel_sim import drawing
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.pilots import PILOTS
from uav_duel_sim.viewer.progress import WindowRate, progress_record
from uav_duel_sim.viewer.scene import ArenaFrame, SceneBuilder, events_between


def frame_of(arena: BatchArena, episode: int, t: int, p: ArenaParams) -> ArenaFrame:
    st = arena.state
    return ArenaFrame(
        episode, t, p.t_max, st.pos[0, :, 0].tolist(), st.pos[0, :, 1].tolist(), st.yaw[0].tolist(),
        st.speed[0].tolist(), st.cooldown[0].tolist(), st.returns[0].tolist(), st.hits[0].tolist(),
        st.times_hit[0].tolist(),
    )  # fmt: skip


def fight(p: ArenaParams, episodes: int, seed: int):  # type: ignore[no-untyped-def]
    """(frame before, frame after, the core's step info) for every step of scripted red vs random blue."""
    arena, rng = BatchArena(p, n_envs=1, seed=seed), np.random.default_rng(seed)
    team = np.asarray(p.teams)
    for ep in range(episodes):
        obs = arena.reset()
        prev = frame_of(arena, ep, 0, p)
        for t in range(1, p.t_max + 1):
            red = PILOTS["scripted"](obs, rng, p, team=team, cooldown=arena.cooldown)
            blue = PILOTS["random"](obs, rng, p, team=team, cooldown=arena.cooldown)
            act = np.where(team == 0, red, blue)
            res = arena.step(act)
            obs = res.obs
            cur = frame_of(arena, ep, t, p)
            yield prev, cur, res.info
            prev = cur


@pytest.mark.parametrize("params", [{}, {"t_cool": 2, "r_hit": 0.3}, {"cooldown_starts_on": "hit"}])
def test_shots_from_states_are_the_cores_shots(params: dict[str, object]) -> None:
    p = ArenaParams(**params)
    n_shots = n_hits = 0
    for prev, cur, info in fight(p, episodes=4, seed=3):
        shots, victims = events_between(prev, cur, p)
        shot, hit = info["shot"][0], info["hits"][0]
        # What the state shows: every shot with cooldown_starts_on=shot, only the hits otherwise.
        want = np.flatnonzero(shot if p.cooldown_starts_on == "shot" else hit).tolist()
        assert [s.shooter for s in shots] == want
        assert [s.hit for s in shots] == hit[want].tolist()
        for s in shots:
            assert (s.x, s.y, s.yaw) == (cur.x[s.shooter], cur.y[s.shooter], cur.yaw[s.shooter])
        assert [v.uav for v in victims] == np.flatnonzero(info["times_hit"][0]).tolist()
        n_shots, n_hits = n_shots + len(shots), n_hits + int(hit.sum())
    assert n_shots > 10 and n_hits > 0  # the fight had shots and hits to compare


def test_no_events_across_episodes_or_at_step_0() -> None:
    p = ArenaParams()
    steps = list(fight(p, episodes=1, seed=1))
    first, last = steps[0][0], steps[-1][1]
    assert events_between(last, first, p) == ([], [])  # step 0 of an episode: nothing happened yet
    later = steps[10][1]
    later_other = ArenaFrame(**{**later.__dict__, "episode": later.episode + 1})
    shots, victims = events_between(last, later_other, p)  # another episode: no counters to compare
    assert victims == [] and all(not s.hit for s in shots)


def scene_class():  # type: ignore[no-untyped-def]
    from foxglove.messages import SceneUpdate

    schema = SceneUpdate.get_schema()
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def test_scene_draws_the_frame() -> None:
    p = ArenaParams(r_hit=0.2, c_min=0.5)
    steps = list(fight(p, episodes=2, seed=0))
    prev, cur, _ = next((a, b, i) for a, b, i in steps if i["shot"][0].any() and i["hits"][0].any())
    shots, victims = events_between(prev, cur, p)
    builder = SceneBuilder(p, p.names, label="arena1")
    scene = scene_class().FromString(builder.build(cur, shots, victims, 1_700_000_000_123_456_789).encode())
    by_id = {e.id: e for e in scene.entities}
    assert [d.type for d in scene.deletions] == [1]  # the first update clears the panel (type All)
    assert set(by_id) == {"bounds", "shots", "hits", "info", *(f"uav/{n}" for n in p.names)}
    for i, name in enumerate(p.names):
        e = by_id[f"uav/{name}"]
        assert e.frame_id == "arena" and e.texts[0].text == name
        pose = e.arrows[0].pose
        assert (pose.position.x, pose.position.y) == (cur.x[i], cur.y[i])  # exact: float64 both ways
        assert 2 * math.atan2(pose.orientation.z, pose.orientation.w) == pytest.approx(cur.yaw[i], abs=1e-12)
        team_rgb = drawing.TEAM_RGB[0 if i < p.n_red else 1]
        color = e.arrows[0].color
        assert (color.r, color.g, color.b) == pytest.approx(team_rgb)
        assert dict((k.key, k.value) for k in e.metadata)["hits"] == str(int(cur.hits[i]))
    info = {k.key: k.value for k in by_id["info"].metadata}
    assert (int(info["episode"]), int(info["step"])) == (cur.episode, cur.step)
    # One cone per shot: apex at the shooter, the arc at r_hit within acos(c_min) of its heading.
    cones = by_id["shots"].lines
    assert len(cones) == len(shots) and len(by_id["shots"].triangles) == len(shots)
    for shot, cone in zip(shots, cones, strict=True):
        apex, *arc = [(q.x, q.y) for q in cone.points]
        assert apex == (shot.x, shot.y) and len(arc) == drawing.CONE_POINTS
        for x, y in arc:
            assert math.hypot(x - shot.x, y - shot.y) == pytest.approx(p.r_hit)
            off = math.remainder(math.atan2(y - shot.y, x - shot.x) - shot.yaw, 2 * math.pi)
            assert abs(off) <= math.acos(p.c_min) + 1e-9
        rgb = drawing.SHOT_HIT_RGB if shot.hit else drawing.SHOT_MISS_RGB
        assert (cone.color.r, cone.color.g, cone.color.b) == pytest.approx(rgb)
    assert [(s.pose.position.x, s.pose.position.y) for s in by_id["hits"].spheres] == [
        (v.x, v.y) for v in victims
    ]
    s = p.half_size
    assert [(q.x, q.y) for q in by_id["bounds"].lines[0].points] == [(-s, -s), (s, -s), (s, s), (-s, s)]
    again = scene_class().FromString(builder.build(cur, [], [], 0).encode())
    assert not again.deletions  # only the first update clears


def test_progress_record_and_rate() -> None:
    class Status:  # the TrainingStatus fields (rclpy's message and rosbags' dataclass alike)
        algorithm, episodes, env_steps, updates = "cm-maddpg", 12, 1200, 150
        win_rate, win_window, tau_exp = 0.625, 200, 0.75
        policy_versions, update_backlog, batches_lost = [3, 5, 4], 7, 0

    rate = WindowRate(window_s=10.0)
    for t, n in ((0.0, 0.0), (1.0, 20.0), (2.0, 40.0), (13.0, 300.0)):
        rate.add(t, n)
    assert rate.rate() == pytest.approx((300 - 40) / 11)  # samples older than the window dropped
    rec = progress_record(Status(), rate.rate())
    assert rec["weights_version"] == 5 and rec["win_rate"] == 0.625 and rec["tau_exp"] == 0.75
    assert rec["updates_per_s"] == pytest.approx(23.636, abs=1e-3) and rec["episodes"] == 12


def test_shipped_layout_is_the_generated_one() -> None:
    from uav_duel_sim.viewer.layout import SHIPPED, layout_json, viewer_layout

    repo_file = Path(__file__).resolve().parents[2] / "ros2_ws/src/uav_duel_sim/config/foxglove_layout.json"
    assert SHIPPED.resolve() == repo_file.resolve()
    assert repo_file.read_text() == layout_json(viewer_layout()), (
        "regenerate: python -m uav_duel_sim.viewer.layout --out ros2_ws/src/uav_duel_sim/config/foxglove_layout.json"
    )
    text = repo_file.read_text()
    for topic in ("/arena/scene", "/arena/markers", "/learner/status.win_rate", "/learner/status.tau_exp"):
        assert topic in text
    assert "/learner/progress.updates_per_s" in text and "/episode_result" in text


def batched_fight(p: ArenaParams, n: int, episodes: int, seed: int):  # type: ignore[no-untyped-def]
    """(serialized ArenaStateBatch, arena 0's episode, the core's state, its step info or None at step 0)
    for every step of `episodes` rounds of N arenas, scripted red vs random blue: the bytes as the arena
    node publishes them."""
    from rclpy.serialization import serialize_message

    from uav_duel_sim import convert

    arena, rng = BatchArena(p, n_envs=n, seed=seed), np.random.default_rng(seed)
    team = np.asarray(p.teams)
    msg = convert.make_state_batch(p.names, p.n_red, p.t_max, n)
    stamp = convert.sim_time(0, p.dt)
    for ep in range(episodes):
        obs, info = arena.reset(), None
        for t in range(p.t_max + 1):
            if t > 0:
                red = PILOTS["scripted"](obs, rng, p, team=team, cooldown=arena.cooldown)
                blue = PILOTS["random"](obs, rng, p, team=team, cooldown=arena.cooldown)
                res = arena.step(np.where(team == 0, red, blue))
                obs, info = res.obs, res.info
            convert.fill_state_batch(msg, ep * n, t, stamp, arena.packed_state(), arena.cooldown)
            yield serialize_message(msg), ep * n, arena.state, info


@pytest.mark.parametrize(
    "params", [{}, {"t_cool": 2, "r_hit": 0.3}, {"cooldown_starts_on": "hit"}, {"fire_timing": "before_move"}]
)
def test_batched_frames_keep_the_cores_hit_counters(params: dict[str, object]) -> None:
    """Arena k of an ArenaStateBatch: its poses, and hit counters from the core's firing test that equal
    the core's own counters step by step (so shots, hits and victims are drawn as for ArenaState)."""
    from uav_duel_sim.viewer.frames import ARENA_STATE_BATCH_TYPE, STATE_DECODERS

    p, n, k = ArenaParams(**params), 4, 2
    reader = STATE_DECODERS[ARENA_STATE_BATCH_TYPE]
    dec = reader.make(p)
    prev, n_hits = None, 0
    for data, episode, st, info in batched_fight(p, n, episodes=3, seed=5):
        assert reader.frame(data, n, dec) is None  # not an arena of the message
        assert reader.frame(data, k, dec) is not None  # (a re-sent state changes nothing: read twice)
        cur = reader.frame(data, k, dec)
        assert cur is not None and (cur.episode, cur.t_max) == (episode + k, p.t_max)
        pos = st.pos[k]
        want_pose = (pos[:, 0].tolist(), pos[:, 1].tolist(), st.yaw[k].tolist(), st.speed[k].tolist())
        assert (cur.x, cur.y, cur.yaw, cur.speed) == want_pose
        assert list(cur.hits) == st.hits[k].tolist() and list(cur.times_hit) == st.times_hit[k].tolist()
        if info is not None:
            shots, victims = events_between(prev, cur, p)
            hit = info["hits"][k]
            want = np.flatnonzero(info["shot"][k] if p.cooldown_starts_on == "shot" else hit).tolist()
            assert [s.shooter for s in shots] == want and [s.hit for s in shots] == hit[want].tolist()
            assert [v.uav for v in victims] == np.flatnonzero(info["times_hit"][k]).tolist()
            n_hits += int(hit.sum())
        prev = cur
    assert n_hits > 0 and dec.unjudged == 0
    assert reader.holds(dec) == "arenas 0..3 (n_envs 4)" and reader.arenas(dec) == [0, 1, 2, 3]
