"""Zero-shot 4D segmentation (SALT Sec. 3.4): prompts, promptable segmenters (watershed, SAM2),
Algorithm 2, 4D NMS; the live profile's voxel map; the baseline labeler."""

from salt_common.lazy import lazy_exports

# the stage cores by module (loaded on first use)
__all__, __getattr__ = lazy_exports(__name__, {
    "label_space": "LabelSpace", "live_map": "LiveMapConfig LiveObjectMap",
    "pipeline": "PipelineConfig ZeroShotSegmentation", "segmentation_stage": "SegmentationStage"})
