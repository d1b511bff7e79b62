"""salt_sim: procedural LiDAR scenes with exact per-point ground truth.

The core (scene, sensors, raycast, trajectory, materials, simulate) is pure numpy;
``bag_output`` and ``cli`` add the rosbag2 / SemanticKITTI writing.
"""

from salt_sim.simulate import Frame, SensorFrame, simulate

__all__ = ["Frame", "SensorFrame", "simulate"]
