"""The one namespace rule (ros_topics.arena_topic / topic_namespace), pure: no DDS, no node.

The table was written from the five resolvers it replaced (ros_io.arena_topic and resolve_arena_topic, the
learner node's arena_topic, the replay node's remap, resim's _suffix_ns and the recorder's _arena_ns, all
as of 09f92ca): every row is what the old function returned for that input, named in the row's comment.
"""

from __future__ import annotations

import pytest

from uav_duel_sim.ros_topics import ARENA_STATE_BATCH_TOPIC, ARENA_STATE_TOPIC, arena_topic, topic_namespace

# (namespace, topic, node namespace, absolute name)
RESOLVED = [
    ("", "arena/state", "/", "/arena/state"),  # ros_io.arena_topic
    ("/", "arena/state", "/", "/arena/state"),  # ros_io.arena_topic
    ("arena1", "arena/state", "/", "/arena1/arena/state"),  # ros_io.arena_topic
    ("/arena1", "arena/state", "/", "/arena1/arena/state"),  # ros_io.arena_topic
    ("arena1/", "arena/state", "/", "/arena1/arena/state"),  # ros_io.arena_topic
    ("/arena1/", "arena/state", "/", "/arena1/arena/state"),  # ros_io.arena_topic
    (" arena1 ", "arena/state", "/", "/arena1/arena/state"),  # ros_io.arena_topic
    ("/a/b/", "arena/state", "/", "/a/b/arena/state"),  # ros_io.arena_topic
    ("/arena1", "/clock", "/", "/clock"),  # ros_io.arena_topic
    ("", "arena/state", "/", "/arena/state"),  # resolve_arena_topic
    ("", "arena/state", "/tools", "/tools/arena/state"),  # resolve_arena_topic
    ("", "arena/state", "/a/b", "/a/b/arena/state"),  # resolve_arena_topic
    ("/", "arena/state", "/tools", "/arena/state"),  # resolve_arena_topic
    ("//", "arena/state", "/tools", "/arena/state"),  # resolve_arena_topic
    (" / ", "arena/state", "/tools", "/arena/state"),  # resolve_arena_topic
    ("arena2", "arena/state", "/tools", "/arena2/arena/state"),  # resolve_arena_topic
    ("/arena2/", "arena/state", "/tools", "/arena2/arena/state"),  # resolve_arena_topic
    ("arena2", "/learner/status", "/tools", "/learner/status"),  # resolve_arena_topic
    ("", "uav/adv1/state", "/tools", "/tools/uav/adv1/state"),  # resolve_arena_topic
    ("", "", "/", "/"),  # learner arena_topic
    ("/", "", "/", "/"),  # learner arena_topic
    ("arena1", "", "/", "/arena1/"),  # learner arena_topic
    ("/arena1/", "", "/", "/arena1/"),  # learner arena_topic
    ("/arena1", "transitions", "/", "/arena1/transitions"),  # learner arena_topic
]

# (replay's namespace parameter, recorded topic, republished name): a recorded name moves under the
# namespace as a relative one
REPLAYED = [
    ("/replay", "/arena/state", "/replay/arena/state"),  # replay remap
    ("replay/", "/arena/state", "/replay/arena/state"),  # replay remap
    ("", "/arena/state", "/arena/state"),  # replay remap
    ("/replay", "/learner/weights/adv1", "/replay/learner/weights/adv1"),  # replay remap
    (" r ", "/a1/arena/state", "/r/a1/arena/state"),  # replay remap
]

# (topic, relative suffix, namespace or None)
NAMESPACE_OF = [
    ("/arena/state", "arena/state", "/"),  # resim _suffix_ns
    ("/a1/arena/state", "arena/state", "/a1"),  # resim _suffix_ns
    ("/a/b/arena/state", "arena/state", "/a/b"),  # resim _suffix_ns
    ("/a1arena/state", "arena/state", None),  # resim _suffix_ns
    ("/a1/arena/state_batch", "arena/state", None),  # resim _suffix_ns
    ("/a1/arena/state_batch", "arena/state_batch", "/a1"),  # resim _suffix_ns
    ("x/arena/state", "arena/state", "x"),  # resim _suffix_ns
    ("/a1/episode_result", "episode_result", "/a1"),  # resim _suffix_ns
    ("/clock", "arena/state", None),  # resim _suffix_ns
]


@pytest.mark.parametrize(("namespace", "topic", "node_namespace", "want"), RESOLVED)
def test_arena_topic_resolves_like_the_old_resolvers(
    namespace: str, topic: str, node_namespace: str, want: str
) -> None:
    assert arena_topic(namespace, topic, node_namespace) == want
    if node_namespace == "/":  # the default: "" is the root namespace
        assert arena_topic(namespace, topic) == want


@pytest.mark.parametrize(("namespace", "recorded", "want"), REPLAYED)
def test_a_recorded_topic_moves_under_the_replay_namespace(namespace: str, recorded: str, want: str) -> None:
    assert arena_topic(namespace, recorded.lstrip("/")) == want


@pytest.mark.parametrize(("topic", "suffix", "want"), NAMESPACE_OF)
def test_topic_namespace_finds_the_arena_of_a_topic(topic: str, suffix: str, want: str | None) -> None:
    assert topic_namespace(topic, suffix) == want


@pytest.mark.parametrize("namespace", ["/", "/a1", "/a/b"])
@pytest.mark.parametrize("suffix", [ARENA_STATE_TOPIC, ARENA_STATE_BATCH_TOPIC, "uav/adv1/state"])
def test_topic_namespace_inverts_arena_topic(namespace: str, suffix: str) -> None:
    assert topic_namespace(arena_topic(namespace, suffix), suffix) == namespace
