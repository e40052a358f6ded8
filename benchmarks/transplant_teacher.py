"""A MAGIC checkpoint with another checkpoint's Teacher: does a Teacher that knows more than the Learner's own
behaviour cloning help the game? (issue 10)

    .venv/bin/python benchmarks/transplant_teacher.py \\
        --learner=outputs/demo_curve/pickcube_relxy_n10_s0/checkpoints/last/pretrained_model \\
        --teacher=outputs/teacher200/checkpoints/last/pretrained_model --output=outputs/tune/ckpt_teacher200

Copies `--learner` (config, processors, weights) to `--output` and replaces every `teacher.*` tensor with
`--teacher`'s; both must share the Teacher's architecture. The observation statistics stay the Learner's.
Then `magic-finetune --policy.path=<output> --teacher_lr=0` plays the game with that Teacher frozen.

`--parts` names other modules to take instead (tensor-name prefixes: `brain.one_step`, `muscle`, `eye`, ...), so
a finished game's checkpoint can be given back one module of its start at a time: which module lost the skill?
(issue 12, `docs/results/libero_object_game_hold_commands.sh` step 9).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_magic.scripts.cli import parse_config


@dataclass
class TransplantConfig:
    learner: Path | None = None  # pretrained_model folder whose Eye, Brain, Muscle and critics are kept
    teacher: Path | None = None  # pretrained_model folder whose Teacher is taken
    output: Path | None = None  # new pretrained_model folder; must not exist
    parts: list[str] = field(default_factory=lambda: ["teacher"])  # prefixes of the tensors taken from --teacher


def main() -> None:
    from safetensors.torch import load_file, save_file

    cfg = parse_config(TransplantConfig, "benchmarks/transplant_teacher.py")
    if None in (cfg.learner, cfg.teacher, cfg.output):
        raise SystemExit("--learner, --teacher and --output are required")
    if cfg.output.exists():
        raise SystemExit(f"--output {str(cfg.output)!r} exists")
    weights = load_file(cfg.learner / "model.safetensors")
    prefixes = tuple(part.rstrip(".") + "." for part in cfg.parts)
    teacher = {k: v for k, v in load_file(cfg.teacher / "model.safetensors").items() if k.startswith(prefixes)}
    mine = {k: v.shape for k, v in weights.items() if k.startswith(prefixes)}
    if not mine:
        raise SystemExit(f"--parts {cfg.parts} name no tensor of {cfg.learner} (prefixes: "
                         f"{sorted({'.'.join(k.split('.')[:2]) for k in weights})})")
    if {k: v.shape for k, v in teacher.items()} != mine:
        raise SystemExit(f"{cfg.teacher}'s {cfg.parts} do not match {cfg.learner}'s (tensors or shapes differ)")
    weights.update(teacher)
    staging = cfg.output.with_name(f".{cfg.output.name}.tmp")
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(cfg.learner, staging)
    save_file(weights, staging / "model.safetensors", metadata={"format": "pt"})
    staging.rename(cfg.output)
    print(f"{cfg.output}: {cfg.learner} with the {cfg.parts} of {cfg.teacher} ({len(teacher)} tensors)")


if __name__ == "__main__":
    main()
