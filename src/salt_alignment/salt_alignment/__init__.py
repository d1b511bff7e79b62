"""SALT-ROS data alignment core (SALT Sec. 3.3, Algorithm 1, Appendix B), importable without rclpy.

Modules: ``render`` (voxel hull renderer and point splat), ``pseudo_colour`` (Eq. hsi with batch
statistics), ``rig`` (co-visible pseudo-camera rig, BEV / origin-view ablations), ``optimise``
(Eq. t / Eq. r greedy batched search), ``texture_distance`` (frequency statistics and the texture
distance h), ``metric_net`` + ``metric_cli`` (deep fast clustering metric network, ``salt train-metric``).
The synthetic street superframes of the tests and benchmarks are a test fixture:
``test/alignment/alignment_synthetic.py``."""

from salt_common.lazy import lazy_exports

# the stage cores by module (loaded on first use)
__all__, __getattr__ = lazy_exports(__name__, {
    "pseudo_camera": "PseudoCameraConfig PseudoCameraStage"})
