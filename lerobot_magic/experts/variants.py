"""Imperfect teachers for the noisy-teacher experiments: a scripted expert degraded in a named, seeded way.

A `TeacherVariant` is data (a frozen dataclass, one preset per name in `VARIANTS`); `VariantExpert` applies
it to any task's expert on the *executed* command, so the demos record what the degraded teacher actually
did and every task gets every variant without task-specific code:

  noisy        Gaussian noise on the commanded TCP pose (position metres, rotation radians, about a random
               axis) and timing jitter: with probability `stale_prob` the previous command is sent again
               (a late controller), so the motion stutters.
  suboptimal   detours (the target is bent away by a smooth bump of `detour_size` metres over
               `detour_steps` steps, in a random direction) and hesitations (the arm holds still for a
               few steps); the task is still done, just badly.
  adversarial  from a random moment on, the TCP heads for a decoy point (a wrong goal) instead of where
               the expert would go, carrying whatever it holds; such episodes mostly fail, so the preset
               keeps failed episodes (flagged by next.success in the dataset).
  perturbed    not an imperfect teacher but perturbed execution (DART, Laskey et al. 2017): the arm runs
               the suboptimal preset's detours, while the demo records what the expert commanded at each
               state it was pushed to (`records="intended"`). The demos then visit states off the expert's
               own path, each labelled with the expert's correction from there.

Collect them with `--hold-steps 0`: a noisy arm never comes to rest, and most tasks count success only
with the robot static. Randomness comes from one torch generator seeded by (variant seed, first episode seed of the batch), so an
episode is reproduced by its seed, whichever worker recorded it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from lerobot_magic import se3
from lerobot_magic.experts.base import Expert, limit_step, pose_matrix_to_action


@dataclass(frozen=True)
class TeacherVariant:
    name: str = "clean"
    position_noise: float = 0.0  # m, std of the noise on the commanded TCP position
    rotation_noise: float = 0.0  # rad, std of the rotation noise angle
    stale_prob: float = 0.0  # per-step probability of re-sending the previous command (timing jitter)
    detour_prob: float = 0.0  # per-step probability of starting a detour (when none is running)
    detour_size: float = 0.0  # m, peak displacement of a detour
    detour_steps: int = 12  # steps a detour lasts (the bump rises and falls over them)
    hesitation_prob: float = 0.0  # per-step probability of starting a hesitation
    hesitation_steps: tuple[int, int] = (3, 10)  # how long the arm holds still, uniform in [lo, hi]
    decoy: bool = False  # adversarial: head for a wrong goal from a random moment on
    decoy_start: tuple[float, float] = (0.15, 0.45)  # when, as a fraction of the task's step budget
    decoy_distance: tuple[float, float] = (0.15, 0.30)  # m, horizontal distance of the decoy from the TCP
    keep_failed: bool = False  # record episodes that do not succeed (collection default for this preset)
    records: str = "executed"  # the action a demo records: "executed" (degraded) or "intended" (the expert's own)

    def __post_init__(self):
        if self.records not in ("executed", "intended"):
            raise ValueError(f"TeacherVariant {self.name!r}: records must be 'executed' or 'intended'; got {self.records!r}")

    @property
    def is_clean(self) -> bool:
        return self == TeacherVariant(name=self.name)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


VARIANTS: dict[str, TeacherVariant] = {
    v.name: v
    for v in (
        TeacherVariant("clean"),
        TeacherVariant("noisy_low", position_noise=0.005, rotation_noise=0.05, stale_prob=0.1),
        TeacherVariant("noisy_high", position_noise=0.01, rotation_noise=0.1, stale_prob=0.2),
        TeacherVariant("suboptimal", detour_prob=0.03, detour_size=0.06, detour_steps=12,
                       hesitation_prob=0.04, hesitation_steps=(3, 8)),
        TeacherVariant("adversarial", decoy=True, keep_failed=True),
        TeacherVariant("perturbed", detour_prob=0.015, detour_size=0.04, detour_steps=8, records="intended"),
    )
}


def teacher_variant(name: str) -> TeacherVariant:
    if name not in VARIANTS:
        raise ValueError(f"Unknown teacher variant {name!r}; available: {sorted(VARIANTS)}")
    return VARIANTS[name]


class VariantExpert(Expert):
    """Wraps `base` and degrades its commands as `variant` says. Call `seed(seeds)` after each env reset."""

    max_translation_per_step = 0.03  # m, how fast the adversarial excursion moves (as the experts do)

    def __init__(self, base: Expert, variant: TeacherVariant, variant_seed: int = 0, max_episode_steps: int = 100):
        super().__init__(base.task)
        self.base, self.variant, self.variant_seed = base, variant, variant_seed
        self.name = f"{base.name}+{variant.name}"
        self.max_episode_steps = max_episode_steps
        self.generator: torch.Generator | None = None
        self._state: dict[str, torch.Tensor] | None = None
        self._intended: torch.Tensor | None = None  # the base expert's command at the last act()

    def recorded(self, executed: torch.Tensor) -> torch.Tensor:
        return self._intended if self.variant.records == "intended" else executed

    def seed(self, seeds: list[int], device=None) -> None:
        self.generator = torch.Generator(device=device or "cpu")
        # Mix the two seeds so variant seed 0 and 1 on the same episode do not share noise.
        self.generator.manual_seed((self.variant_seed * 1_000_003 + int(seeds[0])) % (2**63))

    def reset(self, mask: torch.Tensor | None = None) -> None:
        self.base.reset(mask)
        if self._state is not None:
            keep = torch.zeros_like(self._state["step"], dtype=torch.bool) if mask is None else ~torch.as_tensor(mask)
            for key, value in self._state.items():
                fresh = self._fresh(len(keep), value.device)[key]
                self._state[key] = torch.where(keep.reshape(-1, *[1] * (value.dim() - 1)), value, fresh)

    def _fresh(self, n: int, device) -> dict[str, torch.Tensor]:
        v = self.variant
        g = self.generator
        rand = lambda *shape: torch.rand(*shape, generator=g, device=device, dtype=torch.float64)  # noqa: E731
        lo, hi = v.decoy_start
        return {
            "step": torch.zeros(n, dtype=torch.long, device=device),
            "previous": torch.zeros(n, 7, dtype=torch.float32, device=device),
            "detour_left": torch.zeros(n, dtype=torch.long, device=device),
            "detour_dir": torch.zeros(n, 3, dtype=torch.float64, device=device),
            "hesitate_left": torch.zeros(n, dtype=torch.long, device=device),
            "decoy_step": ((lo + (hi - lo) * rand(n)) * self.max_episode_steps).long(),
            "decoy_angle": 2 * math.pi * rand(n),
            "decoy_radius": v.decoy_distance[0] + (v.decoy_distance[1] - v.decoy_distance[0]) * rand(n),
            "decoy": torch.full((n, 3), float("nan"), dtype=torch.float64, device=device),
        }

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u = env.unwrapped
        n, device = u.num_envs, u.device
        if self.generator is None:
            self.seed([0], device)
        if self._state is None or self._state["step"].shape[0] != n:
            self._state = self._fresh(n, device)
        st, v, g = self._state, self.variant, self.generator
        command = self.base.act(env)
        self._intended = command
        tcp = se3.pose_from_pos_quat(self.base_frame(env).to_base_pose(u.agent.tcp_pose.raw_pose))
        target = se3.make_pose(se3.euler_xyz_to_matrix(command[:, 3:6].double()), command[:, :3].double())
        gripper = command[:, 6].double()
        uniform = lambda: torch.rand(n, generator=g, device=device, dtype=torch.float64)  # noqa: E731

        if v.decoy:
            # The decoy is placed when the excursion starts: a point at the TCP's height, off to one side.
            starting = (st["step"] == st["decoy_step"]) & torch.isnan(st["decoy"][:, 0])
            offset = torch.stack([st["decoy_radius"] * st["decoy_angle"].cos(),
                                  st["decoy_radius"] * st["decoy_angle"].sin(),
                                  torch.zeros_like(st["decoy_radius"])], dim=-1)
            st["decoy"] = torch.where(starting[:, None], tcp[:, :3, 3] + offset, st["decoy"])
            decoying = ~torch.isnan(st["decoy"][:, 0])
            decoy_pose = se3.make_pose(tcp[:, :3, :3], torch.nan_to_num(st["decoy"]))
            toward = limit_step(tcp, decoy_pose, self.max_translation_per_step, 0.0)
            target = torch.where(decoying[:, None, None], toward, target)

        if v.detour_prob > 0:
            start = (st["detour_left"] == 0) & (uniform() < v.detour_prob)
            direction = torch.randn(n, 3, generator=g, device=device, dtype=torch.float64)
            direction = direction / direction.norm(dim=-1, keepdim=True).clamp_min(1e-9)
            st["detour_dir"] = torch.where(start[:, None], direction, st["detour_dir"])
            st["detour_left"] = torch.where(start, torch.full_like(st["detour_left"], v.detour_steps), st["detour_left"])
            phase = 1.0 - st["detour_left"].double() / v.detour_steps  # 0 -> 1 over the detour
            bump = torch.where(st["detour_left"] > 0, v.detour_size * torch.sin(math.pi * phase), torch.zeros_like(phase))
            target = se3.make_pose(target[:, :3, :3], target[:, :3, 3] + bump[:, None] * st["detour_dir"])
            st["detour_left"] = (st["detour_left"] - 1).clamp_min(0)

        if v.hesitation_prob > 0:
            lo, hi = v.hesitation_steps
            start = (st["hesitate_left"] == 0) & (uniform() < v.hesitation_prob)
            length = torch.randint(lo, hi + 1, (n,), generator=g, device=device)
            st["hesitate_left"] = torch.where(start, length, st["hesitate_left"])
            # Hold the current pose; the gripper keeps doing what the expert asks (a pause, not a drop).
            target = torch.where((st["hesitate_left"] > 0)[:, None, None], tcp, target)
            st["hesitate_left"] = (st["hesitate_left"] - 1).clamp_min(0)

        if v.position_noise > 0 or v.rotation_noise > 0:
            dp = v.position_noise * torch.randn(n, 3, generator=g, device=device, dtype=torch.float64)
            axis = torch.randn(n, 3, generator=g, device=device, dtype=torch.float64)
            axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-9)
            angle = v.rotation_noise * torch.randn(n, 1, generator=g, device=device, dtype=torch.float64)
            R = se3.axis_angle_to_matrix(axis * angle) @ target[:, :3, :3]
            target = se3.make_pose(R, target[:, :3, 3] + dp)

        out = pose_matrix_to_action(target, gripper)
        if v.stale_prob > 0:
            stale = (uniform() < v.stale_prob) & (st["step"] > 0)
            out = torch.where(stale[:, None], st["previous"], out)
        st["previous"] = out
        st["step"] = st["step"] + 1
        return out


def make_variant_expert(base: Expert, variant: str | TeacherVariant, variant_seed: int, max_episode_steps: int) -> Expert:
    """`base` itself for the clean variant (no wrapper, bit-identical demos), else the wrapped expert."""
    variant = teacher_variant(variant) if isinstance(variant, str) else variant
    if variant.is_clean:
        return base
    return VariantExpert(base, variant, variant_seed, max_episode_steps)
