"""The Foxglove layout of the project (config/foxglove_layout.json), built with the SDK's layout types.

    python -m uav_duel_sim.viewer.layout                       # the shipped file's content, to stdout
    python -m uav_duel_sim.viewer.layout --namespace /arena1 --out my_layout.json

Panels: a 3D panel on the arena's scene (the viewer's SceneUpdate, and the arena's MarkerArray where a
bag holds it), a Plot of the learner's win rate and tau_exp (from TrainingStatus itself, so it plots a
bag too), a Plot of updates/s and the weights version (the viewer's progress channel: live only), and a
Raw Messages panel on the episode results. Topic names come from ros_topics; the file in the repository
is this module's output (a test checks they agree).

``--play UAV`` writes the layout of a person flying UAV (config/foxglove_play_layout.json, `make play`,
docs/play.md): the same 3D panel, a Teleop panel on the UAV's cmd_vel, a fire button (a Publish panel
sending std_msgs/Bool true on its fire topic) and a score panel (the viewer's score record of the last
episode).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import foxglove.layouts as fl

from uav_duel_sim import ros_topics
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.viewer.scene import FRAME_ID

SHIPPED = Path(__file__).resolve().parents[2] / "config" / "foxglove_layout.json"  # in the source tree
SHIPPED_PLAY = SHIPPED.with_name("foxglove_play_layout.json")
PLAY_NAMESPACE, PLAY_UAV = "/arena1", "adv1"  # make play's arena and the person's UAV
TELEOP_RATE_HZ = 10.0  # Teleop panel publications per second while a button is held (fresher than 0.5 s)


def _arena_panel(namespace: str) -> fl.ThreeDeePanel:
    """The 3D panel: the viewer's scene of the arena (and the arena's MarkerArray where a bag holds it)."""
    half = ArenaParams().half_size
    return fl.ThreeDeePanel(
        title="arena",
        config=fl.ThreeDeeConfig(
            follow_tf=FRAME_ID,
            follow_mode="follow-none",
            camera_state=fl.ThreeDeeCameraState(
                distance=4.0 * half,
                perspective=False,
                phi=0.0,
                theta_offset=90.0,
                target_offset=(0.0, 0.0, 0.0),
            ),
            topics={
                ros_topics.arena_topic(
                    namespace, ros_topics.SCENE_TOPIC
                ): fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                ros_topics.arena_topic(
                    namespace, ros_topics.MARKERS_TOPIC
                ): fl.BaseRendererRosMarkerTopicSettings(visible=True),
            },
            layers={
                "grid": fl.BaseRendererGridLayerSettings(
                    visible=True, frame_id=FRAME_ID, size=2.0 * half, divisions=10, color="#ffffff22"
                )
            },
        ),
    )


def viewer_layout(namespace: str = "", learner_prefix: str = ros_topics.DEFAULT_LEARNER_PREFIX) -> fl.Layout:
    """The layout for one arena namespace ('' = the root) and one learner."""
    status = ros_topics.training_status_topic(learner_prefix)
    progress = ros_topics.learner_progress_topic(learner_prefix)
    arena = _arena_panel(namespace)
    learning = _plot("learning", status, [("win_rate", "win rate (W200)"), ("tau_exp", "tau_exp")], 0.0)
    rates = _plot(
        "learner rates (live)",
        progress,
        [("updates_per_s", "updates/s"), ("weights_version", "weights version")],
    )
    results = fl.RawMessagesPanel(
        title="episode results",
        config=fl.RawMessagesConfig(
            topic_path=ros_topics.arena_topic(namespace, ros_topics.EPISODE_RESULT_TOPIC), expansion="all"
        ),
    )
    side = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(content=learning), fl.SplitItem(content=rates), fl.SplitItem(content=results)],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=3, content=arena), fl.SplitItem(proportion=2, content=side)],
        )
    )


def play_layout(namespace: str = PLAY_NAMESPACE, uav: str = PLAY_UAV) -> fl.Layout:
    """A person flying `uav` of the arena in `namespace`: 3D view, Teleop, fire button, score (docs/play.md)."""
    cmd = ros_topics.arena_topic(namespace, ros_topics.uav_cmd_vel_topic(uav))
    fire = ros_topics.arena_topic(namespace, ros_topics.uav_fire_topic(uav))
    teleop = fl.TeleopPanel(
        title=f"fly {uav}",
        config=fl.TeleopConfig(
            topic=cmd,
            publish_rate=TELEOP_RATE_HZ,
            up_button=fl.TeleopButton(field="linear-x", value=1.0),
            down_button=fl.TeleopButton(field="linear-x", value=-1.0),
            left_button=fl.TeleopButton(field="angular-z", value=1.0),
            right_button=fl.TeleopButton(field="angular-z", value=-1.0),
            stop_button=fl.TeleopButton(field="linear-x", value=0.0),
            auto_send_stop_on_release=True,
        ),
    )
    fire_button = fl.PublishPanel(
        title="fire",
        config=fl.PublishConfig(
            topic_name=fire,
            datatype="std_msgs/msg/Bool",
            button_text="FIRE",
            button_tooltip=f"{uav} fires once, as soon as its weapon is ready",
            button_color="#d62728",
            advanced_view=False,
            value='{"data": true}',
        ),
    )
    score = fl.RawMessagesPanel(
        title="score (last episode)",
        config=fl.RawMessagesConfig(
            topic_path=ros_topics.arena_topic(namespace, ros_topics.SCORE_TOPIC), expansion="all"
        ),
    )
    controls = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(proportion=2, content=teleop),
            fl.SplitItem(proportion=1, content=fire_button),
            fl.SplitItem(proportion=3, content=score),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=_arena_panel(namespace)),
                fl.SplitItem(proportion=2, content=controls),
            ],
        )
    )


def _plot(title: str, topic: str, fields: list[tuple[str, str]], min_y: float | None = None) -> fl.PlotPanel:
    """A time plot of some fields of one topic (by receive time: a bag's log time, live the arrival)."""
    series = [
        fl.PlotSeries(value=f"{topic}.{f}", label=label, timestamp_method="receiveTime")
        for f, label in fields
    ]
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, min_y_value=min_y))


def layout_json(layout: fl.Layout) -> str:
    """The layout as the file holds it: the SDK's JSON, indented."""
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--namespace", default="", help="the arena namespace to show ('' = the root)")
    ap.add_argument("--learner-prefix", default=ros_topics.DEFAULT_LEARNER_PREFIX)
    ap.add_argument("--play", metavar="UAV", help="the layout of a person flying UAV (make play)")
    ap.add_argument("--out", type=Path, help="write here instead of stdout")
    args = ap.parse_args(argv)
    if args.play:
        text = layout_json(play_layout(args.namespace or PLAY_NAMESPACE, args.play))
    else:
        text = layout_json(viewer_layout(args.namespace, args.learner_prefix))
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
