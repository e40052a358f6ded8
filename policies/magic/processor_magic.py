"""Pre/post-processors for MAGIC: LeRobot's standard pipeline, with one departure.

`observation.tcp_pose` and `observation.environment_state` are left out of normalisation: the policy
needs the metric TCP pose to anchor a segment (relative positions, absolute rotations) and to turn
the generated segment back into `pd_ee_pose` targets, and both feed the observation representation
(lerobot_magic/observation.py), which works in fixed metric units because per-column mean/std turns
near-constant quaternion columns into huge inputs. Actions are SE(3) targets and stay unnormalised
(IDENTITY in the config).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.factory import make_policy_processor_pipelines

from lerobot_magic.envs.maniskill import OBS_ENV_STATE, OBS_TCP_POSE

from .configuration_magic import MagicConfig


@ProcessorStepRegistry.register(name="magic_batch_tcp_pose")
@dataclass
class BatchTcpPoseStep(ObservationProcessorStep):
    """Give a single (7,) TCP pose a batch axis; LeRobot's batch step only knows state, env and images."""

    def observation(self, observation: dict[str, Tensor]) -> dict[str, Tensor]:
        pose = observation.get(OBS_TCP_POSE)
        if isinstance(pose, Tensor) and pose.dim() == 1:
            observation[OBS_TCP_POSE] = pose.unsqueeze(0)
        return observation

    def transform_features(self, features):
        return features


def make_magic_pre_post_processors(
    config: MagicConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    normalized_inputs = {k: ft for k, ft in config.input_features.items() if k not in (OBS_TCP_POSE, OBS_ENV_STATE)}
    return make_policy_processor_pipelines(
        input_steps=[
            RenameObservationsProcessorStep(rename_map={}),
            AddBatchDimensionProcessorStep(),
            BatchTcpPoseStep(),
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
