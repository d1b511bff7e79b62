"""Odometry (KISS-ICP with the IMU prior, multi-LiDAR merge), keyframes and superframes (SALT Sec. 3.2)."""

from salt_common.lazy import lazy_exports

# the stage cores by module (loaded on first use)
__all__, __getattr__ = lazy_exports(__name__, {
    "keyframes": "KeyframeConfig KeyframeSelector", "odometry": "OdometryConfig",
    "odometry_stage": "OdometryFrame OdometryStage",
    "superframe": "Superframe SuperframeBuilder SuperframeConfig", "sync": "FrameSynchroniser"})
