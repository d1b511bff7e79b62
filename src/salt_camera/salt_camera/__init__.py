"""Optional camera mode (issue 20): LiDAR-camera association and image-guided refinement of the presegment
labels. Pure numpy / OpenCV / SciPy cores, no ROS; the graph node that calls them lives elsewhere."""

from salt_common.lazy import lazy_exports

# the cores by module (loaded on first use)
__all__, __getattr__ = lazy_exports(__name__, {
    "association": "Association associate point_segments",
    "camera_model": "CameraModel DISTORTION_MODELS",
    "frame_refine": "CameraStageConfig CameraStageResult CameraView label_with_cameras",
    "image_codec": "ImageDecodeError decode_image",
    "image_segments": "ImageSegmentConfig segment_image",
    "matching": "match_image",
    "refine": "RefineConfig RefineStats ground_subsets refine_labels"})
