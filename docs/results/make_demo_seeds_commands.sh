#!/bin/bash
# issue 10, 2026-12-22 (third session): is make demo's gain (80 -> 90 % on its own seed 1000 and tuning seeds 1e6,
# make_demo_2026-12-22.json) more than that seed's luck, and does the game's new distill_weight (300) hold where the
# old one (10) fell, on training seeds and evaluation seeds neither was chosen on?
# make demo's recipe exactly (magic-train, 3000 steps at batch 256 on datasets/pickcube_state, 50 demos; the A0 game,
# 10 000 env steps, evaluated every 2500), for training seeds 2001-2003 (the game's seed = the training seed), each
# checkpoint followed by two games: distill_weight 300 (the default) and 10 (the default before); 30 evaluation
# episodes from the report seeds 3 000 000. Then (step `onepass`) the same 300 games with the coupling's VJP through one
# Muscle pass (--coupling_flow_steps=1, offline training's default) instead of the whole 10-step unroll: the game's
# largest cost after its warm-up, measured for the game-speed target.
# Two lanes share one queue, from the repository root (copy the file first if you will edit it while it runs):
#   bash docs/results/make_demo_seeds_commands.sh run & bash docs/results/make_demo_seeds_commands.sh run &
#   bash docs/results/make_demo_seeds_commands.sh onepass & bash docs/results/make_demo_seeds_commands.sh onepass &
#   bash docs/results/make_demo_seeds_commands.sh gather
# Then (fourth session, step `direction`, two lanes) the shipped direction preset (A0_dir_outcome_sceptical, which pulls
# at 10 since) from seed 2002's checkpoint, where A0 at 10 fell to 0 %, at its pull of 10 and at 300; the one-pass VJP;
# then `gather_direction`.
source docs/results/pickcube_n10_lib.sh  # waitfor, run_queue (OMP_NUM_THREADS=1 per lane)
OUT=outputs/make_demo_seeds C=outputs/make_demo_seeds/claims
mkdir -p $OUT $C
CK() { echo $OUT/train_s$1/checkpoints/last/pretrained_model; }
job() {
  case $1 in
    train_s*) local s=${1#train_s}
      [ -f $OUT/train_s$s/summary.json ] && return
      rm -rf $OUT/train_s$s
      HF_HUB_OFFLINE=1 .venv/bin/magic-train --dataset_root=datasets/pickcube_state --dataset_repo_id=local/pickcube_state \
        --output_dir=$OUT/train_s$s --steps=3000 --batch_size=256 --log_freq=100 --seed=$s --progress=false \
        > outputs/logs/make_demo_seeds_$1.log 2>&1 ;;
    g*_s*) local w=${1%%_s*} s=${1#*_s} extra=""; w=${w#g}
      case $w in *p*) extra="--coupling_flow_steps=${w#*p}"; w=${w%p*} ;; esac  # g300p1: one Muscle pass in the VJP
      [ -f $OUT/$1/summary.json ] && return
      rm -rf $OUT/$1
      .venv/bin/magic-finetune --coupling_flow_steps=null --policy.path=$(CK $s) --env.task=PickCube-v1 --dataset_root=datasets/pickcube_state \
        --dataset_repo_id=local/pickcube_state --preset=A0 --seed=$s --env_steps=10000 --eval_episodes=30 \
        --eval_seed=3000000 --eval_freq=2500 --rerun=off --progress=false --distill_weight=$w $extra \
        --output_dir=$OUT/$1 > outputs/logs/make_demo_seeds_$1.log 2>&1 ;;
    d*_s*) local w=${1%%_s*} s=${1#*_s}; w=${w#d}  # d10_s2002: the shipped direction preset at pull 10 (or 300)
      [ -f $OUT/$1/summary.json ] && return
      rm -rf $OUT/$1
      .venv/bin/magic-finetune --policy.path=$(CK $s) --env.task=PickCube-v1 --dataset_root=datasets/pickcube_state \
        --dataset_repo_id=local/pickcube_state --preset=A0_dir_outcome_sceptical --seed=$s --env_steps=10000 --eval_episodes=30 \
        --eval_seed=3000000 --eval_freq=2500 --rerun=off --progress=false --distill_weight=$w \
        --output_dir=$OUT/$1 > outputs/logs/make_demo_seeds_$1.log 2>&1 ;;
  esac
}
deps() {
  case $1 in
    g*_s*|d*_s*) echo train_s${1#*_s} ;;
  esac
}
case $1 in
  run) run_queue train_s2001 train_s2002 g300_s2001 g300_s2002 train_s2003 g10_s2001 g10_s2002 g300_s2003 g10_s2003 ;;
  onepass) run_queue g300p1_s2001 g300p1_s2002 g300p1_s2003 ;;
  # (fourth session) the direction presets pull at 10 now: do they hold a working policy where A0 at 10 fell (seed 2002)?
  direction) run_queue train_s2002 d10_s2002 d300_s2002 ;;
  gather_direction) .venv/bin/python benchmarks/gather_games.py --seeds='[2002]' --name=make_demo_seeds_direction \
    --note="make demo's recipe, training seed 2002's checkpoint (the one where A0 at distill_weight 10 fell to 0 %), 10 000 env steps, 30 report episodes from 3 000 000; the direction preset with the one-pass VJP (the default), A0 at 300 with one pass (g300p1), A0 at 10 with the whole unroll (g10, make_demo_seeds.json's); one seed; step direction of docs/results/make_demo_seeds_commands.sh" \
    --runs="{\"A0_dir_outcome_sceptical, pull 10 (its preset's)\": \"$OUT/d10_s{seed}\",
      \"A0_dir_outcome_sceptical, pull 300\": \"$OUT/d300_s{seed}\",
      \"A0, pull 300\": \"$OUT/g300p1_s{seed}\", \"A0, pull 10 (unroll)\": \"$OUT/g10_s{seed}\"}" ;;
  gather) .venv/bin/python - $OUT docs/results/make_demo_seeds.json <<'PY'
import json, statistics, sys
out, path = sys.argv[1], sys.argv[2]
seeds = [2001, 2002, 2003]
result = {"question": "make demo's A0 game over training seeds it was not tuned on, on report seeds; distill_weight 300 "
                      "(the game's default) against 10 (the default before)",
          "recipe": "magic-train 3000 steps, batch 256, datasets/pickcube_state (50 demos); A0, 10 000 env steps, "
                    "eval every 2500 on 30 episodes from seed 3 000 000; game seed = training seed",
          "command": "bash docs/results/make_demo_seeds_commands.sh run (two lanes), onepass, then gather", "games": {}}
import os
for w in ("300", "10", "300p1"):
    if not all(os.path.exists(f"{out}/g{w}_s{s}/summary.json") for s in seeds):
        print(f"g{w}: not every seed has run; left out")
        continue
    runs = {s: json.load(open(f"{out}/g{w}_s{s}/summary.json")) for s in seeds}
    once = {s: [e["success_once"] for e in r["evals"]] for s, r in runs.items()}
    end = {s: [e["success_at_end"] for e in r["evals"]] for s, r in runs.items()}
    n = len(next(iter(once.values())))
    name = f"distill_weight_{w[:3]}_one_pass_vjp" if w.endswith("p1") else f"distill_weight_{w}"
    result["games"][name] = {
        "env_step": [e["env_step"] for e in runs[seeds[0]]["evals"]],
        "success_once_per_seed": once, "success_at_end_per_seed": end,
        "success_once_mean": [statistics.mean(once[s][i] for s in seeds) for i in range(n)],
        "success_once_std": [statistics.pstdev(once[s][i] for s in seeds) for i in range(n)],
        "success_at_end_mean": [statistics.mean(end[s][i] for s in seeds) for i in range(n)],
        "gain_per_seed": {s: once[s][-1] - once[s][0] for s in seeds},
        "lowest_per_seed": {s: min(once[s]) for s in seeds},
        "beta_mean": {s: r["beta"]["mean"] for s, r in runs.items()},
        "env_steps_per_s": {s: r["env_steps_per_s"] for s, r in runs.items()}}
    g = result["games"][name]
    print(f"{name}: success_once mean", [round(100 * m, 1) for m in g["success_once_mean"]],
          "std", [round(100 * m, 1) for m in g["success_once_std"]], "per seed", {s: [round(100 * v) for v in c] for s, c in once.items()})
json.dump(result, open(path, "w"), indent=2)
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
for name, g in result["games"].items():
    x = g["env_step"]
    for ax, key in zip(axes, ("success_once", "success_at_end")):
        per_seed = g[f"{key}_per_seed"]
        mean = [sum(c[i] for c in per_seed.values()) / len(per_seed) for i in range(len(x))]
        std = [(sum((c[i] - mean[i]) ** 2 for c in per_seed.values()) / len(per_seed)) ** 0.5 for i in range(len(x))]
        ax.errorbar(x, [100 * m for m in mean], yerr=[100 * v for v in std], capsize=3, marker="o", label=name)
        ax.set_title(key)
        ax.set_xlabel("env steps of the A0 game")
axes[0].set_ylabel("% of 30 report episodes (seeds 3e6...)")
axes[0].legend(fontsize=8)
fig.suptitle("make demo's recipe (PickCube-v1, 50 demos, 3000 offline steps, A0 game): mean +- std over training seeds 2001-2003")
fig.tight_layout()
fig.savefig(path.replace(".json", ".png"), dpi=110)
PY
  ;;
esac
