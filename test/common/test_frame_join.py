"""salt_common.frame_join.FrameJoin (pure) and salt_common.join_stage.JoinStageNode (one process, messages
handed to its callback, no DDS traffic): a frame is processed once all its inputs are in, the end of
stream processes what it can and reports every frame that can never complete."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest
from param_checks import ros as ros  # the fixture: an rclpy context on a domain of its own

from salt_common.frame_join import FrameJoin, JoinInput


@dataclass
class Msg:
    frame_index: int
    camera_index: int = 0
    camera_count: int = 1
    name: str = ""


IMAGES = JoinInput("/img", per_frame=lambda m: m.camera_count, key=lambda m: m.camera_index, burst=True)


def test_ordered_frames_leave_in_order_once_complete() -> None:
    join = FrameJoin([JoinInput("/a"), IMAGES])
    assert join.add("/a", Msg(1)) == []
    assert join.add("/img", Msg(1, 1, 2)) == []  # frame 1: 1 of 2 images
    assert join.add("/img", Msg(1, 0, 2)) == []  # frame 1 complete, but frame 0 is not in yet
    assert join.add("/a", Msg(0)) == []
    frames = join.add("/img", Msg(0))
    assert [f.index for f in frames] == [0, 1] and all(f.complete for f in frames)
    assert [m.camera_index for m in frames[1].parts["/img"]] == [0, 1]  # in key order
    assert frames[1].one("/a") == Msg(1) and frames[1].one("/nothing") is None
    assert len(join) == 0 and join.next_frame == 2


def test_the_count_a_message_gives_wins_and_a_repeated_key_replaces() -> None:
    join = FrameJoin([IMAGES])
    assert join.add("/img", Msg(0, 0, 1)) != []  # one image said: one image wanted
    assert join.add("/img", Msg(1, 0, 3)) == [] and join.wanted(1, "/img") == 3
    assert join.add("/img", Msg(1, 0, 3, "again")) == [] and len(join.held[1]["/img"]) == 1
    assert join.wanted(2, "/img") is None


def test_unordered_frames_leave_as_each_completes() -> None:
    join = FrameJoin([JoinInput("/a"), JoinInput("/b")], ordered=False)
    assert join.add("/a", Msg(3)) == []
    assert [f.index for f in join.add("/b", Msg(3))] == [3]
    assert join.add("/a", Msg(1)) == []


def test_flush_hands_over_every_held_frame_in_order_incomplete_ones_marked() -> None:
    join = FrameJoin([JoinInput("/a"), IMAGES])
    join.add("/a", Msg(0))  # frame 0: no image ever
    join.add("/a", Msg(1))
    join.add("/img", Msg(1))  # frame 1 complete, held behind frame 0
    join.add("/img", Msg(3, 0, 2))  # frame 3: 1 of 2 images, no '/a'
    frames = join.flush()
    assert [(f.index, f.complete) for f in frames] == [(0, False), (1, True), (3, False)]
    assert frames[0].describe() == "'/a' 1 of 1, '/img' 0 of ?"
    assert frames[2].describe() == "'/a' 0 of ?, '/img' 1 of 2"
    assert len(join) == 0 and join.flush() == []
    assert join.add("/a", Msg(2)) == [] and join.late == [(2, "/a")]  # already handed over: not held


def test_a_topic_named_twice_is_refused() -> None:
    with pytest.raises(ValueError, match="twice"):
        FrameJoin([JoinInput("/a"), JoinInput("/a")])


def _stage_class() -> type:
    from salt_common.join_stage import JoinedFrame, JoinStageNode
    from salt_common.params import ParamSpec
    from salt_msgs.msg import PointLabels, PseudoImage

    specs = [ParamSpec("output_topic", "/out", ""), ParamSpec("end_timeout_s", 0.0, "")]

    class Stage(JoinStageNode):
        output_type = PointLabels

        def __init__(self, **kwargs: Any) -> None:
            super().__init__("join_stage_test", specs, **kwargs)
            self.sent: list[tuple[int, int]] = []
            self.connect_inputs([JoinInput("/labels", PointLabels),
                                 JoinInput("/img", PseudoImage, per_frame=lambda m: m.camera_count,
                                           key=lambda m: m.camera_index, burst=True)])

        def process(self, frame: JoinedFrame) -> list[Any]:
            if frame.index == 2:
                return None  # handled otherwise: not timed
            return [PointLabels(frame_index=frame.index, labels=[len(frame.parts["/img"])])]

        def incomplete(self, frame: JoinedFrame) -> tuple[list[Any], str]:
            return [PointLabels(frame_index=frame.index)], "fallback"

        def published_hook(self, msg: Any) -> None:
            self.sent.append((msg.frame_index, len(msg.labels)))

    return Stage


def test_join_stage_node_processes_joined_frames_and_reports_incomplete_ones(ros) -> None:
    from salt_msgs.msg import PointLabels, PseudoImage

    node = _stage_class()(context=ros)
    errors: list[str] = []
    node.get_logger().error = errors.append  # type: ignore[method-assign]
    for index in range(4):
        node.receive("/labels", PointLabels(frame_index=index))
        if index != 1:  # frame 1 never gets its images
            for camera in range(2):
                node.receive("/img", PseudoImage(frame_index=index, camera_index=camera, camera_count=2))
    assert node.sent == [(0, 1)]  # frame 2 is held behind frame 1 (ordered), frame 3 too
    assert node.end.stream.received == {"/labels": 4, "/img": 6}
    report = node.finish()
    assert node.sent == [(0, 1), (1, 0), (3, 1)]  # frame 1's fallback, frame 2 handled by the stage itself
    assert errors == ["frame 1: inputs incomplete at the end of stream ('/labels' 1 of 1, '/img' 0 of ?); "
                      "fallback"]
    assert report.outputs == 3 and len(report.stage_ms) == 2  # frames 0 and 3 timed
    node.destroy_node()
