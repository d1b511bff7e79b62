"""Segmentation: the baseline labeler now; SALT's prompts, segmenters and NMS next."""
