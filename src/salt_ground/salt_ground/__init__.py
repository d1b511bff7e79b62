"""Ground split (Patchwork++) and ground ids: regions that stop at class borders, or the paper's fuzzy c-means."""

from salt_common.lazy import lazy_exports

# the stage cores by module (loaded on first use)
__all__, __getattr__ = lazy_exports(__name__, {
    "ground_cluster": "GroundClusterConfig GroundClusterer",
    "ground_regions": "GroundRegionConfig GroundRegions", "ground_split": "GroundSplitConfig",
    "ground_stages": "GroundClusterStage GroundSplitStage"})
