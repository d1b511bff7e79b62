"""The live profile's ground stages (``salt_bringup.live_ground``): in a process of their own they give the
labels the inline stages give, bit for bit; a lost process is said once and the frames go on inline."""

from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from scipy.spatial import cKDTree

from salt_aggregation.sync import PendingFrame
from salt_bringup.composed import node_values, odometry_stage
from salt_bringup.live_ground import FrameGround, GroundSetup, LiveGround, world_of
from salt_ground.ground_stages import GroundClusterStage, split_config
from salt_segmentation.label_space import LabelSpace

BAGS = Path(__file__).resolve().parents[2] / "bags"


def demo_frames(count: int) -> list[PendingFrame]:
    frames = []
    with AnyReader([BAGS / "urban64.mcap"]) as reader:
        clouds = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/PointCloud2"]
        for connection, stamp, raw in reader.messages(connections=clouds):
            frames.append(PendingFrame(stamp_ns=stamp, clouds={connection.topic: (stamp, reader.deserialize(
                raw, connection.msgtype))}))
            if len(frames) == count:
                break
    return frames


def ground_setup() -> GroundSetup:
    cluster = node_values({}, "ground_cluster", "salt_ground.ground_cluster_node")
    split = split_config(node_values({}, "ground_split", "salt_ground.ground_split_node"))
    return GroundSetup(split, cluster["method"], cluster, every_frames=3,
                       unclustered_id=LabelSpace().unclustered_ground_id)


def labels_of(ground: FrameGround, frames: list[PendingFrame], kill_at: int | None = None) -> list[np.ndarray]:
    """The ground labels of each frame as the live graph makes them (split on the merged cloud, ids after the
    odometry); ``kill_at``: the ground process killed just before that frame."""
    odometry = odometry_stage(node_values({"odometry": {"lidar_topics": list(frames[0].clouds)}}, "odometry",
                                          "salt_aggregation.odometry_node"))
    out = []
    for index, pending in enumerate(frames):
        if index == kill_at:
            ground.stage.process.kill()
            ground.stage.process.join(30)
        frame = odometry.push(pending, ground.begin)
        split, problem = ground.split()
        assert problem is None
        ground.post_ids(frame.frame_index, frame.points, frame.pose, world_of(frame.points, frame.pose))
        labels = ground.ids()
        assert len(labels) == len(split) == len(frame.points)
        out.append(labels)
    ground.close()
    return out


def test_ground_process_gives_the_inline_labels_bit_for_bit():
    frames = demo_frames(7)  # two region passes (every 3rd frame) and lookups between them
    inline = labels_of(FrameGround(ground_setup(), use_process=False), frames)
    process = FrameGround(ground_setup(), use_process=True)
    assert process.in_process
    in_process = labels_of(process, frames)
    assert process.problems == []
    for index, (a, b) in enumerate(zip(inline, in_process, strict=True)):
        assert a.dtype == b.dtype == np.uint32 and (a == b).all(), f"frame {index}"
    assert all(np.count_nonzero(labels) > 0.2 * len(labels) for labels in inline), "no ground found"


def test_a_lost_ground_process_is_said_and_the_frames_go_on_inline():
    frames = demo_frames(5)
    ground = FrameGround(ground_setup(), use_process=True)
    labels = labels_of(ground, frames, kill_at=2)
    assert not ground.in_process
    assert len(ground.problems) == 1 and "lost at frame 2" in ground.problems[0], ground.problems
    assert len(labels) == len(frames) and all(np.count_nonzero(frame) > 0 for frame in labels)
    inline = labels_of(FrameGround(ground_setup(), use_process=False), frames)
    assert all((a == b).all() for a, b in zip(labels[:2], inline[:2], strict=True))  # before the loss: the same


def test_live_ground_lookup_gives_unseen_cells_the_nearest_known_cells_id():
    """Between region segmentations a frame's ground ids come from the region map; a cell the map has not seen
    takes the id of the nearest known cell of the frame (by the cells' first points)."""
    rng = np.random.default_rng(3)
    seen = np.c_[rng.uniform(0, 20, (40000, 2)), np.zeros(40000)]
    stage = GroundClusterStage("regions", node_values({}, "ground_cluster", "salt_ground.ground_cluster_node"))
    stage.clusterer.add_frame(seen, np.where(seen[:, 0] < 10, 0.2, 0.8))
    ground = LiveGround(stage, 5, 999)
    frame = np.c_[rng.uniform(5, 25, (3000, 2)), np.zeros(3000)]  # nearly half of it beyond the map
    ids = ground.lookup(frame)
    cell = np.floor(frame[:, :2] / stage.clusterer.config.cell_size_m).astype(np.int64)
    _, first, point_cell = np.unique(cell[:, 0] * 100000 + cell[:, 1], return_index=True, return_inverse=True)
    cell_ids = stage.clusterer.ids_of(frame[first])
    known = cell_ids != 0
    assert 0.2 < (~known).mean() < 0.8
    _, nearest = cKDTree(frame[first[known], :2]).query(frame[first[~known], :2])
    cell_ids[~known] = cell_ids[known][nearest]
    assert (ids == cell_ids[point_cell.reshape(-1)]).all() and (ids != 0).all()
    ground.max_grid_cells = 0  # a frame too wide for the dense grid: the same ids by a sort
    assert (ground.lookup(frame) == ids).all()
    assert ground.lookup(np.zeros((0, 3))).shape == (0,)
