"""Pre/post-processors for MAGIC: LeRobot's standard pipeline, with one departure.

`observation.tcp_pose` is left out of normalisation: the policy needs the metric pose to anchor a
segment (relative positions, absolute rotations) and to turn the generated segment back into
`pd_ee_pose` targets. Actions are SE(3) targets and stay unnormalised (IDENTITY in the config).
"""

from __future__ import annotations

from typing import Any

import torch

from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.factory import make_policy_processor_pipelines

from lerobot_magic.envs.maniskill import OBS_TCP_POSE

from .configuration_magic import MagicConfig


def make_magic_pre_post_processors(
    config: MagicConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    normalized_inputs = {k: ft for k, ft in config.input_features.items() if k != OBS_TCP_POSE}
    return make_policy_processor_pipelines(
        input_steps=[
            RenameObservationsProcessorStep(rename_map={}),
            AddBatchDimensionProcessorStep(),
            DeviceProcessorStep(device=config.device),
            NormalizerProcessorStep(
                features={**normalized_inputs, **config.output_features},
                norm_map=config.normalization_mapping,
                stats=dataset_stats,
            ),
        ],
        output_steps=[
            UnnormalizerProcessorStep(
                features=config.output_features, norm_map=config.normalization_mapping, stats=dataset_stats
            ),
            DeviceProcessorStep(device="cpu"),
        ],
    )
