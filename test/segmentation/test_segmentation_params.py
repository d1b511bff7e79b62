"""The segmentation stage's parameters have one source: PipelineConfig's knobs. The node declares every one
with the dataclass default and bounds, and the graph's salt.yaml restates none of them (pure: no rclpy)."""

from __future__ import annotations

import pytest
from param_checks import SALT_YAML, check_knobs_declared, check_no_default_restated

from salt_bringup.params_file import load_params
from salt_common.config import knob_names
from salt_segmentation.pipeline import PipelineConfig
from salt_segmentation.segmentation_node import NODE_PARAMS, PARAMS, pipeline_config


def test_the_node_declares_every_knob_with_the_dataclass_default_once():
    declared = check_knobs_declared(PARAMS, PipelineConfig)
    assert set(declared) == set(knob_names(PipelineConfig)) | {spec.name for spec in NODE_PARAMS}
    assert not {spec.name for spec in NODE_PARAMS} & set(knob_names(PipelineConfig))


def test_salt_yaml_sets_no_segmentation_value_equal_to_its_default():
    check_no_default_restated(load_params(SALT_YAML)["segmentation"], PARAMS)


def test_the_declared_defaults_build_the_default_config_and_bad_values_name_the_parameter():
    values = {spec.name: spec.default for spec in PARAMS}
    assert pipeline_config(values) == PipelineConfig()
    assert pipeline_config({**values, "fusion.use_4d_nms": False}).fusion.use_4d_nms is False
    with pytest.raises(ValueError, match=r"'segmentation\.watershed\.median_px': .*odd"):
        pipeline_config({**values, "watershed.median_px": 4})
    with pytest.raises(ValueError, match=r"'segmentation\.prompts\.fine_eps_m': .*minimum"):
        pipeline_config({**values, "prompts.fine_eps_m": 0.01})
    with pytest.raises(ValueError, match=r"'segmentation\.sam2\.checkpoint' is empty"):
        pipeline_config({**values, "backend": "sam2"})


def test_the_backend_picks_its_group():
    config = PipelineConfig(backend="sam2")
    assert config.segmenter is config.sam2 and PipelineConfig().segmenter == PipelineConfig().watershed
    config.validate()  # the sam2 group's knobs are declared and checked whichever backend runs
