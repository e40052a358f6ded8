"""Issue 12's experiment on LIBERO-Object: MAGIC from clean vs noisy demos, offline and in the game (A0 vs A1).

    .venv/bin/python benchmarks/libero_object.py --tasks='[0]' --variants='[clean,noisy_high]' --seeds='[0]' \
        --presets='[A0,A1]' --env_steps=5000 --eval_freq=2500 --eval_episodes=20

THE DEMOS ARE SCRIPTED STAND-INS for LIBERO's human demos (`magic-collect --task=libero_object/<i>`,
data/collect_libero.py), degraded by the named variant; the real files work the same way once converted.
For each task and variant: the dataset (`<work_dir>/task<i>_<variant>`, 50 demos from the suite's init states,
collected when missing) in MAGIC's layout (`<magic_dir>/task<i>_<variant>`, `magic-convert libero_magic`); per
seed an offline MAGIC trained on the first `--num_demos` demos (`magic-train`, state-only with the object's
privileged pose) and evaluated on LIBERO's fresh placements for `--eval_seed`...; then per preset the game from
that checkpoint (`magic-finetune --env.task=libero_object/<i>`, D_E = the same demos), evaluated on the same
seeds. A run whose summary exists is reused, so an interrupted benchmark continues and runs can be split over
processes and gathered by a last call with all of them. With `--on_policy_episodes=N`, each offline checkpoint is
also rolled out with an expert lookahead at every decision (benchmarks/teacher_on_policy.py): beta_t where the
Teacher's direction points toward the expert's plan and where it points away. Writes `<output_dir>/<name>.json`
and `.png`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_magic.game.presets import PRESETS
from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]
MAGIC_FLAGS = ["--policy.absolute_xy=false", "--policy.state_columns=[6,7]"]  # gripper qpos; the hand in tcp_pose


@dataclass
class LiberoObjectConfig:
    tasks: list[int] = field(default_factory=lambda: [0])
    variants: list[str] = field(default_factory=lambda: ["clean", "noisy_high"])
    seeds: list[int] = field(default_factory=lambda: [0])
    num_demos: int = 30  # of the 50 collected: init states 0-29 (clean; noisy variants skip failed attempts)
    steps: int = 3000  # offline optimiser steps
    presets: list[str] = field(default_factory=lambda: ["A0", "A1"])  # [] : offline only
    env_steps: int = 5000
    # the fql actor's pull towards the flow Brain in the games (GameConfig.distill_weight; FQL's alpha). None: the
    # game's default. DESIGN.md "Holding a working policy": the default 10 lets the actor's -Q term wreck a 20/20
    # LIBERO policy within 1250 env steps; games with another value get their own run folders
    distill_weight: float | None = None
    # Muscle steps the games' coupling VJP differentiates (GameConfig.coupling_flow_steps: 1 since 2026-12-22; null:
    # the whole unroll, which every committed LIBERO game ran)
    coupling_flow_steps: int | None = 1
    # what the games' grad_clip_norm bounds (GameConfig.grad_clip): "joint" or "per_module"; per-module games get their
    # own run folders ("_pm")
    grad_clip: str = "joint"
    eval_freq: int = 2500
    eval_episodes: int = 20
    eval_seed: int = 1_000_000  # tuning seeds; report on 3_000_000
    rerun: str = "off"  # "save": a .rrd per game run (beta_t on the env-step timeline)
    # per offline checkpoint: the Teacher, the task critic and beta_t on the Learner's own states, this many episodes
    # (benchmarks/teacher_on_policy.py, an expert lookahead at every decision); 0: skipped
    on_policy_episodes: int = 0
    # variants whose offline Teacher is put, frozen, into the clean Learner of the same seed (row
    # "clean+<variant>_teacher"): the Learner and D_E stay clean, only the Teacher is wrong; games keep it frozen
    bad_teachers: list[str] = field(default_factory=list)
    gather_only: bool = False  # start nothing: report the runs that exist and list what is missing
    work_dir: Path = REPO_ROOT / "outputs" / "libero"
    magic_dir: Path = REPO_ROOT / "outputs" / "libero_magic"
    output_dir: Path = REPO_ROOT / "docs" / "results"
    name: str = "libero_object_magic"


class Missing(Exception):
    """A run --gather_only would have had to start."""


def start(args, what: Path) -> None:
    if args.gather_only:
        raise Missing(str(what))


def dataset(args, task: int, variant: str) -> Path:
    from lerobot_magic.data.collect_libero import collect_libero_object
    from lerobot_magic.data.convert_libero import to_magic_layout

    raw, magic = args.work_dir / f"task{task}_{variant}", args.magic_dir / f"task{task}_{variant}"
    if not raw.exists():
        start(args, raw)
        collect_libero_object(task, 50, raw, f"local/libero_{raw.name}", variant)
    if not magic.exists():
        to_magic_layout(raw, magic)
    return magic


def offline(args, task: int, variant: str, seed: int, data: Path) -> tuple[dict, Path]:
    out = args.magic_dir / f"train_task{task}_{variant}_s{seed}"
    if not (out / "summary.json").exists():
        start(args, out)
        subprocess.run([sys.executable, "-m", "lerobot_magic.scripts.train", f"--dataset_root={data}",
                        f"--num_demos={args.num_demos}", f"--steps={args.steps}", "--num_threads=1",
                        f"--task=libero_object/{task}", f"--eval_episodes={args.eval_episodes}",
                        f"--eval_seed={args.eval_seed}", f"--seed={seed}", f"--output_dir={out}", "--progress=false",
                        *MAGIC_FLAGS], check=True)
    return json.loads((out / "summary.json").read_text()), out / "checkpoints" / "last" / "pretrained_model"


def on_policy(args, task: int, variant: str, seed: int, checkpoint: Path) -> dict:
    """benchmarks/teacher_on_policy.py's summary for one offline checkpoint, on the evaluation's seeds."""
    name = f"on_policy_task{task}_{variant}_s{seed}"
    out = args.magic_dir / f"{name}.json"
    if not out.exists():
        start(args, out)
        subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "teacher_on_policy.py"),
                        f"--checkpoints=[{checkpoint}]", f"--task=libero_object/{task}",
                        f"--episodes={args.on_policy_episodes}", f"--seed={args.eval_seed}",
                        f"--output_dir={args.magic_dir}", f"--name={name}", "--progress=false"], check=True)
    from teacher_on_policy import summarise

    return summarise(json.loads(out.read_text())["checkpoints"][str(checkpoint)]["decisions"])  # today's groups


ON_POLICY_KEYS = ("beta_mean", "beta_mean_teacher_right", "beta_mean_teacher_wrong", "teacher_cos_mean",
                  "teacher_cos_positive", "critic_cos_mean", "ranks_expert_higher")


def on_policy_row(summaries: list[dict]) -> dict:
    """Mean +- std over seeds of what decides the coupling, over all decisions and over those off plan (the
    `off_plan_` keys; teacher_on_policy.OFF_PLAN_M): beta_t where the Teacher's direction points toward the expert's
    plan and where it points away, how often it does, and the critic's agreement."""
    row = {"episodes": int(sum(s["episodes"] for s in summaries)), "succeeded": int(sum(s["succeeded"] for s in summaries))}
    for group, prefix in (("all", ""), ("off_plan", "off_plan_")):  # off plan: where a correction is worth making
        row[f"{prefix}decisions"] = int(sum(s[group]["decisions"] for s in summaries))
        for key in ON_POLICY_KEYS:
            values = [s[group][key] for s in summaries if s[group].get(key) is not None]
            row[f"{prefix}{key}"] = float(np.mean(values)) if values else None
            row[f"{prefix}{key}_std"] = float(np.std(values)) if values else None
    return row


def transplanted(args, task: int, bad: str, seed: int, learner: Path, teacher: Path) -> Path:
    """The clean Learner's checkpoint with the `bad` variant's Teacher (benchmarks/transplant_teacher.py)."""
    out = args.magic_dir / f"ckpt_task{task}_clean+{bad}_teacher_s{seed}"
    if not out.exists():
        start(args, out)
        subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "transplant_teacher.py"), f"--learner={learner}",
                        f"--teacher={teacher}", f"--output={out}"], check=True)
    return out


def game(args, task: int, row: str, seed: int, preset: str, data: Path, checkpoint: Path,
         teacher_lr: float | None = None) -> dict:
    from lerobot_magic.game.config import GameConfig, GameEnvConfig, PolicySource
    from lerobot_magic.game.loop import run_game

    # the committed games ran the whole unroll (coupling_flow_steps null) under untagged names
    tag = ("" if args.distill_weight is None else f"_distill{args.distill_weight:g}") + \
        ("" if args.grad_clip == "joint" else "_pm") + \
        ("" if args.coupling_flow_steps is None else f"_vjp{args.coupling_flow_steps}")
    out = args.magic_dir / f"game_task{task}_{row}_{preset}{tag}_s{seed}"
    if not (out / "summary.json").exists():
        start(args, out)
        resume = (out / "checkpoints" / "last").exists()
        overrides = {"coupling_flow_steps": args.coupling_flow_steps}
        if teacher_lr is not None:
            overrides["teacher_lr"] = teacher_lr
        if args.distill_weight is not None:
            overrides["distill_weight"] = args.distill_weight
        if args.grad_clip != "joint":
            overrides["grad_clip"] = args.grad_clip
        run_game(GameConfig(policy=PolicySource(path=str(checkpoint)), env=GameEnvConfig(task=f"libero_object/{task}"),
                            dataset_root=data, dataset_repo_id=f"local/{data.name}", num_demos=args.num_demos,
                            output_dir=out, resume=resume, preset=preset, seed=seed, env_seed=100_000 + 10_000 * seed,
                            env_steps=args.env_steps, eval_episodes=args.eval_episodes, eval_freq=args.eval_freq,
                            eval_seed=args.eval_seed, save_freq=args.eval_freq or args.env_steps, log_freq=25,
                            rerun=args.rerun, progress=False, **overrides), given_flags=set(overrides))
    return json.loads((out / "summary.json").read_text())


def measure_row(args, task: int, name: str, per_seed, missing: list[str]) -> dict | None:
    """One row over `args.seeds`: `per_seed(seed)` -> (offline summary, checkpoint, play(preset) -> game summary).
    With --gather_only a step whose run is absent is left out (the row without an offline run, a preset or the
    on-policy figures without one of their seeds) and named in `missing`."""
    runs, plays = {"offline": [], "on_policy": []}, []
    try:
        for seed in args.seeds:
            summary, checkpoint, play = per_seed(seed)
            runs["offline"].append(summary)
            plays.append((seed, checkpoint, play))
        if args.on_policy_episodes:
            try:
                runs["on_policy"] = [on_policy(args, task, name, seed, ckpt) for seed, ckpt, _ in plays]
            except Missing as m:
                missing.append(str(m))
        for preset in args.presets:
            try:
                runs[preset] = [play(preset) for _, _, play in plays]
            except Missing as m:
                missing.append(str(m))
    except Missing as m:
        missing.append(str(m))
        return None
    row = summarise_row(args, runs)
    print(report_line(args, task, name, row), flush=True)
    return row


def summarise_row(args, runs: dict) -> dict:
    """One results row: offline success, the coupling on the Learner's states, each preset's game, over seeds."""
    from game_presets import runs_row

    success = np.array([s["success_once"] for s in runs["offline"]])
    return {"offline_success_once": float(success.mean()), "offline_success_once_std": float(success.std()),
            "offline_train_s": float(np.mean([s["train_s"] for s in runs["offline"]])),
            **({"teacher_on_policy": on_policy_row(runs["on_policy"])} if runs["on_policy"] else {}),
            **{preset: runs_row(runs[preset], runs[preset][0]["description"]) for preset in args.presets
               if preset in runs}}


def report_line(args, task: int, name: str, row: dict) -> str:
    line = f"task {task} {name}: offline {row['offline_success_once']:.0%} +- {row['offline_success_once_std']:.0%}"
    if "teacher_on_policy" in row:
        b = row["teacher_on_policy"]
        line += (f"; beta_t {b['beta_mean']:.3f} (Teacher right {b['beta_mean_teacher_right']}, "
                 f"wrong {b['beta_mean_teacher_wrong']}; right in {b['teacher_cos_positive']:.0%})")
    for preset in (p for p in args.presets if p in row):
        line += f"; {preset} " + " / ".join(f"{m:.0%}" for m in row[preset]["curve"]["success_once_mean"])
    return line


def main() -> None:
    args = parse_config(LiberoObjectConfig, "benchmarks/libero_object.py")
    run(args, " ".join(["benchmarks/libero_object.py", *sys.argv[1:]]))


def run(args: LiberoObjectConfig, command: str) -> dict:
    args.magic_dir.mkdir(parents=True, exist_ok=True)
    save_config(args, args.magic_dir / f"{args.name}_config.json")
    result = {"what": "MAGIC on LIBERO-Object from scripted stand-ins for the human demos (clean vs degraded), "
                      "offline then the game; state-only with the object's privileged pose",
              "machine": "2 CPU cores, no GPU", "command": command,
              "config": json.loads(json.dumps(vars(args), default=str)), "tasks": {}}
    missing: list[str] = []
    for task in args.tasks:
        per_row = {}
        for variant in args.variants:
            def per_seed(seed, variant=variant):
                data = dataset(args, task, variant)
                summary, checkpoint = offline(args, task, variant, seed, data)
                return summary, checkpoint, lambda preset: game(args, task, variant, seed, preset, data, checkpoint)

            row = measure_row(args, task, variant, per_seed, missing)
            if row is not None:
                per_row[variant] = row
        for bad in args.bad_teachers:
            def per_seed(seed, bad=bad, name=f"clean+{bad}_teacher"):
                clean = dataset(args, task, "clean")
                summary, learner = offline(args, task, "clean", seed, clean)  # the row's Learner is the clean one
                _, teacher = offline(args, task, bad, seed, dataset(args, task, bad))
                checkpoint = transplanted(args, task, bad, seed, learner, teacher)

                def play(preset):  # a game without a Teacher is the clean row's own game
                    if PRESETS[preset].game.get("teacher") == "none":
                        return game(args, task, "clean", seed, preset, clean, learner)
                    return game(args, task, name, seed, preset, clean, checkpoint, teacher_lr=0.0)
                return summary, checkpoint, play

            row = measure_row(args, task, f"clean+{bad}_teacher", per_seed, missing)
            if row is not None:
                per_row[f"clean+{bad}_teacher"] = {"learner": "clean", "teacher": bad, "teacher_frozen_in_games": True,
                                                   **row}
        result["tasks"][str(task)] = per_row
    result["missing"] = missing
    args.output_dir.mkdir(parents=True, exist_ok=True)
    out = args.output_dir / f"{args.name}.json"
    out.write_text(json.dumps(result, indent=2))
    plot(result, args, args.output_dir / f"{args.name}.png")
    print(f"wrote {out}")
    return result


def plot(result: dict, args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(result["tasks"])
    with_beta = any("teacher_on_policy" in row for t in tasks for row in result["tasks"][t].values())
    fig, axes = plt.subplots(1 + with_beta, len(tasks), figsize=(6 * len(tasks), 4.5 * (1 + with_beta)), squeeze=False)
    if with_beta:  # beta_t where the Teacher's direction is right / wrong, per variant
        for ax, task in zip(axes[1], tasks):
            rows = {v: r["teacher_on_policy"] for v, r in result["tasks"][task].items() if "teacher_on_policy" in r}
            x = np.arange(len(rows))
            bars = (("", "right", "all decisions"), ("", "wrong", "all decisions"),
                    ("off_plan_", "right", "off plan (> 2 cm)"), ("off_plan_", "wrong", "off plan (> 2 cm)"))
            for i, (prefix, side, where) in enumerate(bars):
                key = f"{prefix}beta_mean_teacher_{side}"
                ax.bar(x + (i - 1.5) * 0.2, [r.get(key) or 0.0 for r in rows.values()], 0.2,
                       yerr=[r.get(f"{key}_std") or 0.0 for r in rows.values()], color=f"C{i // 2}",
                       hatch="" if side == "right" else "//", alpha=1.0 if side == "right" else 0.6,
                       label=f"Teacher {side}, {where}")
            ax.set_xticks(x, [f"{v.replace('+', chr(10) + '+')}\nright {r['teacher_cos_positive']:.0%}, "
                              f"off plan {r.get('off_plan_decisions', 0)}/{r['decisions']}" for v, r in rows.items()],
                          fontsize=8)
            ax.set_xlim(-0.6, len(rows) - 0.4)
            ax.set_ylabel("beta_t on the Learner's states")
            ax.set_title(f"libero_object/{task}: does beta_t fall where the Teacher is wrong?")
            ax.legend(fontsize=8)
    for ax, task in zip(axes[0], tasks):
        if not args.presets:  # offline only: success per variant
            rows = result["tasks"][task]
            ax.bar(list(rows), [r["offline_success_once"] for r in rows.values()],
                   yerr=[r["offline_success_once_std"] for r in rows.values()])
            ax.set_ylim(0, 1.05)
            ax.set_ylabel("success (offline MAGIC)")
            ax.set_title(f"libero_object/{task}, {args.num_demos} demos")
            continue
        styles = ("o-", "s--", "^:", "d-.")  # one per row; one colour per preset
        for i, (variant, row) in enumerate(result["tasks"][task].items()):
            ax.axhline(row["offline_success_once"], ls=":", lw=1, color="k" if variant == "clean" else "r")
            for j, preset in enumerate(args.presets):
                if preset not in row:
                    continue
                c = row[preset]["curve"]
                mean, std = np.array(c["success_once_mean"]), np.array(c["success_once_std"])
                ax.plot(c["env_step"], mean, styles[i % len(styles)], color=f"C{j}", label=f"{variant} {preset}")
                ax.fill_between(c["env_step"], mean - std, mean + std, color=f"C{j}", alpha=0.1)
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("env step")
        ax.set_ylabel("success")
        ax.set_title(f"libero_object/{task} (dotted: offline)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(f"MAGIC on LIBERO-Object, scripted stand-in demos,\n{args.eval_episodes} fresh placements, "
                 f"seeds {args.seeds}")  # two lines: a one-task figure is 6 inches wide
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
