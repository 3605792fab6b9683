"""bag_scene: a bag copied whole into one MCAP file, plus the arena's scene drawn from the recorded states."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest
from bag_helpers import write_fake_bag
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message

from uav_duel_msgs.msg import ArenaState
from uav_duel_sim.bag.mcap_bag import read_metadata, write_metadata_yaml
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.viewer.bag_scene import main as bag_scene_main
from uav_duel_sim.viewer.bag_scene import write_scene_bag


def scene_decoder(schema_data: bytes):  # type: ignore[no-untyped-def]
    files = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate")).FromString


def read_all(path: Path) -> list[tuple[str, str, bytes, int]]:
    with open(path, "rb") as fh:
        return [
            (ch.topic, sc.name if sc else "", m.data, m.log_time)
            for sc, ch, m in make_reader(fh).iter_messages(log_time_order=True)
        ]


def test_bag_scene_copies_the_bag_and_draws_every_state(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    sent = write_fake_bag(bag, episodes=2, seed=4)
    p = ArenaParams(r_hit=0.3)  # as the recorder stores the arena's own: the cones must use it
    info = read_metadata(bag)
    info["custom_data"] = {"arena_params:/": json.dumps(p.to_dict())}
    write_metadata_yaml(bag, info)
    out = tmp_path / "run_scene.mcap"
    scenes = write_scene_bag(bag, out, rate_hz=0.0, linger_s=0.0)  # one scene per state, no lingering
    msgs = read_all(out)
    original = [(t, d) for t, _, d, _ in msgs if t != "/arena/scene"]
    assert sorted(original) == sorted(sent)  # every message of the bag, bytes as they were
    states = [(d, lt) for t, _, d, lt in msgs if t == "/arena/state"]
    drawn = [(d, lt) for t, _, d, lt in msgs if t == "/arena/scene"]
    assert scenes == {"/": len(states)} and len(drawn) == len(states)
    with open(out, "rb") as fh:
        summary = make_reader(fh).get_summary()
    ch = next(c for c in summary.channels.values() if c.topic == "/arena/scene")
    sc = summary.schemas[ch.schema_id]
    assert (ch.message_encoding, sc.name, sc.encoding) == ("protobuf", "foxglove.SceneUpdate", "protobuf")
    decode = scene_decoder(sc.data)
    cones = 0
    for (sdata, slt), (ddata, dlt) in zip(states, drawn, strict=True):
        assert slt == dlt  # the scene of a state at the state's log time
        state = deserialize_message(sdata, ArenaState)
        ents = {e.id: e for e in decode(ddata).entities}
        meta = {k.key: int(k.value) for k in ents["info"].metadata}
        assert (meta["episode"], meta["step"]) == (state.episode, state.step)
        for u in state.uavs:
            pos = ents[f"uav/{u.name}"].arrows[0].pose.position
            assert (pos.x, pos.y) == (u.pose.x, u.pose.y)
        # A shot restarts the cooldown at t_cool: the cones of this state are exactly those UAVs.
        shooters = [u for u in state.uavs if u.cooldown == p.t_cool and state.step > 0]
        lines = ents["shots"].lines
        assert len(lines) == len(shooters)
        for u, line in zip(shooters, lines, strict=True):
            apex, *arc = line.points
            assert (apex.x, apex.y) == (u.pose.x, u.pose.y)
            assert ((arc[0].x - u.pose.x) ** 2 + (arc[0].y - u.pose.y) ** 2) ** 0.5 == pytest.approx(0.3)
        cones += len(lines)
    assert cones > 5  # random pilots shoot: there was something to draw


def test_bag_scene_rate_and_cli(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_fake_bag(bag, episodes=1, seed=2)  # messages 100 us apart in log time
    assert bag_scene_main([str(bag), "--rate-hz", "200"]) == 0  # at most one scene per 5 ms of log time
    out = tmp_path / "run_scene.mcap"
    msgs = read_all(out)
    states = [lt for t, _, _, lt in msgs if t == "/arena/state"]
    times = [lt for t, _, _, lt in msgs if t == "/arena/scene"]
    assert times[0] == states[0] and all(b - a >= 5_000_000 for a, b in itertools.pairwise(times))
    assert len(times) == pytest.approx((states[-1] - states[0]) / 5e6, abs=2) and len(times) < len(states)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"not an mcap")
    assert bag_scene_main([str(empty)]) == 2


def test_bag_scene_draws_arena_k_of_a_batched_bag(tmp_path: Path) -> None:
    """A batched arena's bag (ArenaStateBatch of a recorder subset: env_ids 0 and 2 of 3): arena 2 drawn."""
    import numpy as np
    from rclpy.serialization import serialize_message

    from uav_duel_sim import convert, ros_topics
    from uav_duel_sim.bag.mcap_bag import BagWriter, TopicInfo
    from uav_duel_sim.bag.qos import profile_dict
    from uav_duel_sim.core.arena import BatchArena

    p, n, k = ArenaParams(t_max=30), 3, 2
    arena, rng = BatchArena(p, n_envs=n, seed=2), np.random.default_rng(2)
    msg = convert.make_state_batch(p.names, p.n_red, p.t_max, n)
    topic = "/arena1/arena/state_batch"
    bag, sent = tmp_path / "batched", []
    with BagWriter(bag) as w:
        w.add_topic(
            TopicInfo(topic, "uav_duel_msgs/msg/ArenaStateBatch", [profile_dict(ros_topics.STATE_QOS)])
        )
        arena.reset()
        for t in range(p.t_max + 1):
            if t:
                arena.step(rng.integers(0, 6, (n, p.n_agents)))
            convert.fill_state_batch(
                msg, 6, t, convert.sim_time(t, p.dt), arena.packed_state(), arena.cooldown
            )
            sub = serialize_message(convert.select_envs(msg, [0, k]))
            w.write(topic, sub, log_time=1_700_000_000_000_000_000 + t * 100_000)
            sent.append((t, arena.packed_state()[k].copy()))
    out = tmp_path / "batched_scene.mcap"
    assert write_scene_bag(bag, out, rate_hz=0.0, arena_index=k) == {"/arena1": len(sent)}
    with open(out, "rb") as fh:
        summary = make_reader(fh).get_summary()
    sc = next(s for s in summary.schemas.values() if s.name == "foxglove.SceneUpdate")
    decode = scene_decoder(sc.data)
    drawn = [decode(d) for t, _, d, _ in read_all(out) if t == "/arena1/arena/scene"]
    assert len(drawn) == len(sent)
    for scene, (t, state) in zip(drawn, sent, strict=True):
        ents = {e.id: e for e in scene.entities}
        meta = {kv.key: int(kv.value) for kv in ents["info"].metadata}
        assert (meta["episode"], meta["step"]) == (6 + k, t)  # arena k plays the round's episode + k
        for i, name in enumerate(p.names):
            pos = ents[f"uav/{name}"].arrows[0].pose.position
            assert (pos.x, pos.y) == tuple(state[i, :2].tolist())
    # an arena the subset does not hold: nothing drawn
    assert write_scene_bag(bag, tmp_path / "none.mcap", rate_hz=0.0, arena_index=1) == {"/arena1": 0}
