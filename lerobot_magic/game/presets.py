"""The paper's ablations (Section 3) as data: each preset is a set of field values from which
`build_configs` makes the run's game config and policy config (new objects, before the run starts;
nothing is patched later). The code below the presets reads plain fields (`teacher`, `coupling`,
`actor`, `queries`, ...) and never asks which preset it is in.

The paper's list skips A8; we keep its numbering.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field, fields, replace


@dataclass(frozen=True)
class Preset:
    description: str
    policy: dict = field(default_factory=dict)  # MagicConfig fields
    game: dict = field(default_factory=dict)  # GameConfig fields


# What every Teacher-guided preset shares; each ablation changes one thing of it.
MAGIC_POLICY = dict(coupling="agreement", lambda_ebm=1.0, lambda_fm=1.0, teacher_negatives="structured")
MAGIC_GAME = dict(teacher="learned", actor="fql", queries="none")
NO_TEACHER_POLICY = dict(coupling="none")
TRUSTED_POLICY = {**MAGIC_POLICY, "coupling": "fixed", "beta_fixed": 1.0}
# The direction presets keep the distillation pull they were measured at (10): at the game's default of 300 the
# direction (weight 1) moves the actor 30 times less, and the best of them lost 14 points of its gain (DESIGN.md
# "The direction presets' pull").
DIRECTION = dict(teacher_direction_weight=1.0, distill_weight=10.0)

PRESETS: dict[str, Preset] = {
    "A0": Preset("full MAGIC: learned EBM+FM Teacher, gradient-agreement coupling", MAGIC_POLICY, MAGIC_GAME),
    "A1": Preset("no Teacher: beta = 0, Q_shaped = Q_task", NO_TEACHER_POLICY, {**MAGIC_GAME, "teacher": "none"}),
    "A2": Preset("EBM-only Teacher (direction = -grad_tau E)", {**MAGIC_POLICY, "lambda_fm": 0.0}, MAGIC_GAME),
    "A3": Preset("FM-only Teacher", {**MAGIC_POLICY, "lambda_ebm": 0.0}, MAGIC_GAME),
    "A4": Preset("oracle Teacher: the scripted expert's own segment from each state", MAGIC_POLICY,
                 {**MAGIC_GAME, "teacher": "oracle"}),
    "A5": Preset("threshold coupling beta = 1[R_T > c]", {**MAGIC_POLICY, "coupling": "threshold"}, MAGIC_GAME),
    "A6": Preset("advantage coupling", {**MAGIC_POLICY, "coupling": "advantage"}, MAGIC_GAME),
    "A7": Preset("naive InfoNCE negatives (in-batch shuffles)", {**MAGIC_POLICY, "teacher_negatives": "naive"},
                 MAGIC_GAME),
    "A9": Preset("DAgger: the expert labels every state the Learner visits; behaviour cloning on D_E",
                 NO_TEACHER_POLICY, dict(teacher="none", actor="bc", queries="dagger")),
    "A10": Preset("ThriftyDAgger: novelty- and risk-gated expert takeovers under a query budget; BC on D_E",
                  NO_TEACHER_POLICY, dict(teacher="none", actor="bc", queries="thrifty")),
    # Beyond the paper's list: the Teacher's reward trusted everywhere, the "fixed shaped reward" the paper's
    # introduction sets MAGIC against (Knox and Stone 2009; Brys et al. 2015); what the coupling must beat under a
    # bad Teacher (DESIGN.md "Holding a working policy").
    "A0_beta1": Preset("A0 with beta = 1 everywhere: the Teacher's reward always shapes Q_shaped", TRUSTED_POLICY,
                       MAGIC_GAME),
    # Beyond the paper's list (DESIGN.md "The Teacher's direction"): the Teacher's direction, pulled back to the
    # subgoal, steers the one-step policy directly; with the agreement coupling, or trusted everywhere.
    "A0_dir": Preset("A0 + the Teacher's direction in the actor, gated by the agreement coupling", MAGIC_POLICY,
                     {**MAGIC_GAME, **DIRECTION}),
    "A0_dir_beta1": Preset("A0 + the Teacher's direction in the actor, beta = 1 everywhere", TRUSTED_POLICY,
                           {**MAGIC_GAME, **DIRECTION}),
    "A6_dir": Preset("A0_dir with A6's advantage coupling: does a step along v_T raise Q_task?",
                     {**MAGIC_POLICY, "coupling": "advantage"}, {**MAGIC_GAME, **DIRECTION}),
    "A4_dir_beta1": Preset("the oracle Teacher's direction in the actor, beta = 1 everywhere", TRUSTED_POLICY,
                           {**MAGIC_GAME, **DIRECTION, "teacher": "oracle"}),
    # Beyond the paper's list (DESIGN.md "An outcome coupling"): beta from a per-episode A/B of acting along the Teacher's
    # direction against acting without, reading no critic.
    "A0_dir_outcome": Preset("A0_dir with the outcome coupling: do episodes stepped along v_T succeed more often?",
                             {**MAGIC_POLICY, "coupling": "outcome"}, {**MAGIC_GAME, **DIRECTION}),
    "A0_dir_outcome_sceptical": Preset("A0_dir_outcome, the Teacher untrusted (beta 0) until its arm leads the trial",
                                       {**MAGIC_POLICY, "coupling": "outcome", "outcome_sceptical": True,
                                        "beta_0": 0.0}, {**MAGIC_GAME, **DIRECTION}),
}


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {list(PRESETS)} or 'custom'")
    return PRESETS[name]


def build_configs(game, policy_config, given_flags: Collection[str] | None = None):
    """(GameConfig, MagicConfig, description) of a run: the preset's values over the given configs
    (`--preset=custom` keeps them as given). The game's N_warm becomes the policy's warm-up, since the
    game counts its own Learner updates; its actor decides which Brain acts, and how many candidates.
    Only training knobs may change, never the architecture. `given_flags` (cli.flags_given): the game fields
    the command line set, each of which wins over the preset's value; None (a config built in code, or read
    from a file): a field that no longer holds its default counts as given."""
    if game.preset == "custom":
        game_values, policy_values, description = {}, {}, "custom (flags as given)"
    else:
        preset = get_preset(game.preset)
        game_values, policy_values, description = preset.game, preset.policy, preset.description
    for what, values, config in (("GameConfig", game_values, game), ("MagicConfig", policy_values, policy_config)):
        unknown = sorted(set(values) - {f.name for f in fields(config)})
        if unknown:
            raise ValueError(f"preset {game.preset!r} sets {unknown}, which are not {what} fields")
    # As with LeRobot's --policy.type, a preset sets defaults and a flag the user gives wins: the flags the command
    # line named, or else a game field that no longer holds its default (one set equal to its default then cannot
    # be told from absent).
    if given_flags is not None:
        given = {k: getattr(game, k) for k in game_values if k in given_flags}
    else:
        defaults = type(game)()
        given = {k: getattr(game, k) for k, v in game_values.items()
                 if getattr(game, k) not in (getattr(defaults, k), v)}
    if given:
        description += " (given: " + ", ".join(f"{k}={v}" for k, v in given.items()) + ")"
    game = replace(game, **{k: v for k, v in game_values.items() if k not in given})
    if game.critic_gradient_parts not in (None, policy_config.critic_gradient_parts):
        # A margin is a spread of random cosines in the chart it was set for: the new parts take their own.
        policy_values = {**policy_values, "critic_gradient_parts": game.critic_gradient_parts, "coupling_margin": None}
    if game.yaw_augmentation is not None:
        policy_values = {**policy_values, "yaw_augmentation": game.yaw_augmentation}
    if game.mirror_augmentation is not None:
        policy_values = {**policy_values, "mirror_augmentation": game.mirror_augmentation}
    # The fql actor improves the one-step policy, so that is the Brain that acts (and is evaluated).
    policy_config = replace(policy_config, **policy_values, warmup_steps=game.warmup_steps,
                            brain_actor="one_step" if game.actor == "fql" else "flow",
                            subgoal_candidates=game.subgoal_candidates, coupling_flow_steps=game.coupling_flow_steps)
    game.validate()
    return game, policy_config, description
