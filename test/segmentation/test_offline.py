"""The whole chain on a short simulated sequence: every point of every frame of every LiDAR gets a label."""

import numpy as np

from salt_segmentation.label_space import LabelSpace
from salt_segmentation.offline import OfflineConfig, label_frames
from salt_segmentation.pipeline import PipelineConfig
from salt_segmentation.superframe_fusion import FusionConfig
from salt_sim.bag_output import merged_scan
from salt_sim.simulate import simulate


def test_every_point_of_every_frame_is_labelled_on_a_simulated_campus_sequence():
    frames = [(f.index, *merged_scan(f), f.pose) for f in simulate("campus", "campus_rig", 8, seed=3, density=0.1)]
    assert len({s.name for s in simulate("campus", "campus_rig", 1, seed=3, density=0.1).__next__().sensors}) == 3
    config = OfflineConfig(pipeline=PipelineConfig(fusion=FusionConfig(window_frames=3)), cameras=2, width=320,
                           height=240)
    labelled = list(label_frames(((i, xyzi[:, :3], xyzi[:, 3], pose) for i, xyzi, _, pose in frames), config))
    assert [lf.frame_index for lf in labelled] == [f[0] for f in frames]
    space = LabelSpace()
    for lf, (_, xyzi, _, _) in zip(labelled, frames, strict=True):
        assert lf.labels.shape == (len(xyzi),)
        assert (lf.labels != 0).all()
    all_labels = np.concatenate([lf.labels for lf in labelled])
    assert space.is_ground(all_labels).any() and space.is_object(all_labels).any()
