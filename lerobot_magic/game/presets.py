"""The paper's ablations (Section 3) as data: each preset is a set of field values, applied once to the
policy config and the game config before the run starts. The code below the presets reads plain fields
(`teacher`, `coupling`, `actor`, `queries`, ...) and never asks which preset it is in.

The paper's list skips A8; we keep its numbering.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Preset:
    description: str
    policy: dict = field(default_factory=dict)  # MagicConfig fields
    game: dict = field(default_factory=dict)  # GameConfig fields


PRESETS: dict[str, Preset] = {
    "A0": Preset("full MAGIC: learned EBM+FM Teacher, gradient-agreement coupling",
                 policy=dict(coupling="agreement", lambda_ebm=1.0, lambda_fm=1.0, teacher_negatives="structured"),
                 game=dict(teacher="learned", actor="critic", queries="none")),
    "A1": Preset("no Teacher: beta = 0, Q_shaped = Q_task",
                 policy=dict(coupling="none"), game=dict(teacher="none", actor="critic", queries="none")),
    "A2": Preset("EBM-only Teacher (direction = -grad_tau E)",
                 policy=dict(coupling="agreement", lambda_ebm=1.0, lambda_fm=0.0, teacher_negatives="structured"),
                 game=dict(teacher="learned", actor="critic", queries="none")),
    "A3": Preset("FM-only Teacher",
                 policy=dict(coupling="agreement", lambda_ebm=0.0, lambda_fm=1.0, teacher_negatives="structured"),
                 game=dict(teacher="learned", actor="critic", queries="none")),
    "A4": Preset("oracle Teacher: the scripted expert's own segment from each state",
                 policy=dict(coupling="agreement"), game=dict(teacher="oracle", actor="critic", queries="none")),
    "A5": Preset("threshold coupling beta = 1[R_T > c]",
                 policy=dict(coupling="threshold", lambda_ebm=1.0, lambda_fm=1.0, teacher_negatives="structured"),
                 game=dict(teacher="learned", actor="critic", queries="none")),
    "A6": Preset("advantage coupling",
                 policy=dict(coupling="advantage", lambda_ebm=1.0, lambda_fm=1.0, teacher_negatives="structured"),
                 game=dict(teacher="learned", actor="critic", queries="none")),
    "A7": Preset("naive InfoNCE negatives (in-batch shuffles)",
                 policy=dict(coupling="agreement", lambda_ebm=1.0, lambda_fm=1.0, teacher_negatives="naive"),
                 game=dict(teacher="learned", actor="critic", queries="none")),
    "A9": Preset("DAgger: the expert labels every state the Learner visits; behaviour cloning on D_E",
                 policy=dict(coupling="none"), game=dict(teacher="none", actor="bc", queries="dagger")),
    "A10": Preset("ThriftyDAgger: novelty- and risk-gated expert takeovers under a query budget",
                  policy=dict(coupling="none"), game=dict(teacher="none", actor="bc", queries="thrifty")),
}


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {list(PRESETS)} or 'custom'")
    return PRESETS[name]
