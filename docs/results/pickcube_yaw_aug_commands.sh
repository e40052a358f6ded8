#!/bin/bash
# issue 10, 2026-12-24: yaw augmentation of the demos (`--policy.yaw_augmentation`, lerobot_magic/augmentation.py).
# The 10-demo PickCube Learner fails by not reaching (DESIGN.md "Making the game learn"); with the translation-invariant
# representation every demo window can be turned about the vertical through its hand, so ten demos show the hand-to-cube
# offset in every direction. Recipe: the clean 10 demos (outputs/datasets/pickcube_10, collection seed 0), 3000
# offline steps, one thread, absolute_xy=false, the gripper's state columns.
# Tuning (training seed 0, tuning seeds 1 000 000..., 50 episodes; outputs/yaw_aug/tune_<mode>_s0): positions 78 %,
# rigid 80 %, against the same recipe's 38 % without augmentation (DESIGN.md, 2026-12-16).
# Report (step `offline`): training seeds 0-2, report seeds 3 000 000..., 50 episodes, the three modes side by side
# (none is the same recipe rerun on this code). One or two lanes share a queue, from the repository root (copy this
# file and the lib first if you will edit the tree while it runs):
#   bash docs/results/pickcube_yaw_aug_commands.sh offline [& bash docs/results/pickcube_yaw_aug_commands.sh offline &]
#   bash docs/results/pickcube_yaw_aug_commands.sh gather_offline
# The report ranked the modes against the tuning seeds (positions 88.7 %, rigid 78.7), so the two are measured again on
# what neither choice saw: training seeds 3-5, evaluation seeds 5 000 000..., 50 episodes:
#   bash docs/results/pickcube_yaw_aug_commands.sh heldout [& ... heldout &], then SEEDS='3 4 5' ... gather_offline
# Tuning probes after the report (training seed 0, tuning seeds 1 000 000..., one run each): positions with 6000 offline
# steps instead of 3000, and A0 / A1 from the seed-0 positions Learner, 10 000 env steps:
#   bash docs/results/pickcube_yaw_aug_commands.sh probe & bash docs/results/pickcube_yaw_aug_commands.sh probe &
# The game from the positions Learners (after the probe: A0 77 -> 90 -> 93 %, A1 77 -> 90 -> 97 % on the tuning seeds),
# the same way as `game` (GAME_STEPS=10000 in the 2026-12-24 session):
#   GAME_STEPS=10000 bash docs/results/pickcube_yaw_aug_commands.sh game_positions [& ... &], then ... gather_game_positions
# The same games continued (`--resume=true` on a copy in $G/positions_long_*) to 30 000, then 50 000 env steps, the
# issue's budget; ... gather_game_positions_long gathers them (2026-12-24, second session):
#   bash docs/results/pickcube_yaw_aug_commands.sh game_positions_long [& ... &], then ... gather_game_positions_long
# Where the positions Learners fail (the three offline checkpoints and the six games at 30k, 50 tuning seeds from 1e6,
# the sim's grasp check and each episode's scene), then success by the goal's height and distance:
#   bash docs/results/pickcube_yaw_aug_commands.sh failure_modes; bash docs/results/pickcube_yaw_aug_commands.sh failure_scenes
# Whether more demos fix the grasp (training seed 0, tuning seeds, 50 episodes; 50 clean demos collected with seed 0):
#   bash docs/results/pickcube_yaw_aug_commands.sh curve_probe [& ... curve_probe &]
# and on the report seeds (3 000 000..., 50 episodes), training seeds 0-2, 25 then 50 demos (outputs/yaw_aug/report_*):
#   bash docs/results/pickcube_yaw_aug_commands.sh curve_report [& ... curve_report &], then ... gather_curve_report
# StackCube-v1 from its first 10 demos (outputs/datasets/stack_100), the same recipe with and without positions
# augmentation, training seed 0, tuning seeds 1 000 000..., 50 episodes:
#   bash docs/results/pickcube_yaw_aug_commands.sh stack_probe & bash docs/results/pickcube_yaw_aug_commands.sh stack_probe &
# The game from the rigid-mode Learners (the mode chosen on the tuning figure, before the report): A0 (the paper's
# agreement coupling, the Learner's own Teacher training) and A1 (no Teacher) at the game's defaults, D_E turned as
# offline (the checkpoint's yaw_augmentation), ${GAME_STEPS:-20000} env steps, 30 report episodes from 3e6 every 5000:
#   bash docs/results/pickcube_yaw_aug_commands.sh game [& bash docs/results/pickcube_yaw_aug_commands.sh game &]
#   bash docs/results/pickcube_yaw_aug_commands.sh gather_game
source docs/results/pickcube_n10_lib.sh  # waitfor, run_queue, OMP_NUM_THREADS=1, D
C=outputs/yaw_aug/claims G=outputs/yaw_aug/games
mkdir -p $C $G
learner() { echo outputs/yaw_aug/$1_s$2; }  # mode seed
train_mode() {  # mode seed eval_seed
  local out=$(learner $1 $2)
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-train --dataset_root=$D/pickcube_10 --num_demos=10 --output_dir=$out --steps=3000 --num_threads=1 \
    --seed=$2 --task=PickCube-v1 --eval_episodes=50 --eval_seed=$3 --progress=false --policy.absolute_xy=false \
    '--policy.state_columns=[7,8]' --policy.yaw_augmentation=$1 > outputs/logs/yaw_$1_s$2.log 2>&1
}
train_positions50() {  # name num_demos seed eval_seed: the positions recipe on the first num_demos of pickcube_50
  [ -f outputs/yaw_aug/$1/summary.json ] || .venv/bin/magic-train --dataset_root=$D/pickcube_50 --num_demos=$2 \
    --output_dir=outputs/yaw_aug/$1 --steps=3000 --num_threads=1 --seed=$3 --task=PickCube-v1 --eval_episodes=50 \
    --eval_seed=$4 --progress=false --policy.absolute_xy=false '--policy.state_columns=[7,8]' \
    --policy.yaw_augmentation=positions > outputs/logs/yaw_$1.log 2>&1
}
job() {
  local s=${1##*_s} m=${1%_s*}
  case $1 in
    c10) build_job c10 ;;
    none_s*|positions_s*|rigid_s*) train_mode $m $s $([ $s -ge 3 ] && echo 5000000 || echo 3000000) ;;
    G_A0_s*|G_A1_s*) play ${m#G_} $s ;;
    GP_A0_s*|GP_A1_s*) play ${m#GP_} $s positions ;;
    GL*_A0_s*|GL*_A1_s*) m=${m#GL}; extend ${m#*_} $s ${m%%_*} ;;
    c50) collect pickcube_50 50 --workers=2 ;;  # the lib's collect; the later --workers wins
    probe_positions_n25_s0|probe_positions_n50_s0) n=${1#probe_positions_n}; train_positions50 $1 ${n%_s0} 0 1000000 ;;
    report_positions_n*) n=${1#report_positions_n}; train_positions50 $1 ${n%_s*} $s 3000000 ;;
    tune_positions6k_s0) [ -f outputs/yaw_aug/$1/summary.json ] || .venv/bin/magic-train --dataset_root=$D/pickcube_10 \
      --num_demos=10 --output_dir=outputs/yaw_aug/$1 --steps=6000 --num_threads=1 --seed=0 --task=PickCube-v1 \
      --eval_episodes=50 --eval_seed=1000000 --progress=false --policy.absolute_xy=false '--policy.state_columns=[7,8]' \
      --policy.yaw_augmentation=positions > outputs/logs/yaw_$1.log 2>&1 ;;
    stack10_none_s0|stack10_positions_s0) m=${m#stack10_}; [ -f outputs/yaw_aug/$1/summary.json ] || .venv/bin/magic-train \
      --dataset_root=$D/stack_100 --num_demos=10 --output_dir=outputs/yaw_aug/$1 --steps=3000 --num_threads=1 --seed=0 \
      --task=StackCube-v1 --eval_episodes=50 --eval_seed=1000000 --progress=false --policy.absolute_xy=false \
      '--policy.state_columns=[7,8]' --policy.yaw_augmentation=$m > outputs/logs/yaw_$1.log 2>&1 ;;
    P_A0_s0|P_A1_s0) [ -f $G/probe_${m#P_}_s0/summary.json ] || .venv/bin/magic-finetune \
      --policy.path=$(learner positions 0)/checkpoints/last/pretrained_model --dataset_root=$D/pickcube_10 \
      --dataset_repo_id=local/pickcube_10 --num_demos=10 --eval_episodes=30 --rerun=off --progress=false --env_steps=10000 \
      --eval_freq=5000 --eval_seed=1000000 --preset=${m#P_} --seed=0 --output_dir=$G/probe_${m#P_}_s0 \
      > outputs/logs/yaw_probe_${m#P_}_s0.log 2>&1 ;;
    *) echo "no job named $1" >&2; return 2 ;;
  esac
}
play() {  # preset seed [learner mode, default rigid]
  local mode=${3:-rigid} out=$G/${3:+$3_}$1_s$2
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --policy.path=$(learner $mode $2)/checkpoints/last/pretrained_model --dataset_root=$D/pickcube_10 \
    --dataset_repo_id=local/pickcube_10 --num_demos=10 --eval_episodes=30 --rerun=off --progress=false \
    --env_steps=${GAME_STEPS:-20000} --eval_freq=5000 --eval_seed=3000000 --preset=$1 --seed=$2 --output_dir=$out \
    > outputs/logs/yaw_game_${3:+$3_}$1_s$2.log 2>&1
}
extend() {  # preset seed env_steps: the 10k positions game, copied once to $G/positions_long_<preset>_s<seed>, resumed to
  # env_steps with the same flags (the game's checkpoint holds its buffers, players and RNG: a continuation, not a restart)
  local src=$G/positions_$1_s$2 out=$G/positions_long_$1_s$2
  [ -f $out/summary.json ] && [ "$(.venv/bin/python -c "import json; print(json.load(open('$out/summary.json'))['env_steps'] >= $3)")" = True ] && return
  [ -d $out ] || cp -r $src $out
  .venv/bin/magic-finetune --resume=true --policy.path=$(learner positions $2)/checkpoints/last/pretrained_model \
    --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 --num_demos=10 --eval_episodes=30 --rerun=off \
    --progress=false --env_steps=$3 --eval_freq=5000 --eval_seed=3000000 --preset=$1 --seed=$2 --output_dir=$out \
    > outputs/logs/yaw_game_long_$1_s$2_$3.log 2>&1
}
deps() { case $1 in c10|c50|tune_*|P_*|stack10_*|GL30000_*) ;; probe_positions_n*|report_positions_n*) echo c50 ;; GL50000_*) echo GL30000_${1#GL50000_} ;; G_*) echo rigid_s${1##*_s} ;; GP_*) echo positions_s${1##*_s} ;; *) echo c10 ;; esac; }
case $1 in
  offline) run_queue c10 none_s0 positions_s0 rigid_s0 none_s1 positions_s1 rigid_s1 none_s2 positions_s2 rigid_s2 ;;
  game_positions_long) run_queue GL30000_A0_s0 GL30000_A1_s0 GL30000_A0_s1 GL30000_A1_s1 GL30000_A0_s2 GL30000_A1_s2 \
    GL50000_A0_s0 GL50000_A1_s0 GL50000_A0_s1 GL50000_A1_s1 GL50000_A0_s2 GL50000_A1_s2 ;;
  game_positions) run_queue GP_A0_s0 GP_A1_s0 GP_A0_s1 GP_A1_s1 GP_A0_s2 GP_A1_s2 ;;
  gather_game_positions) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_yaw_aug_positions_game --h1_against=A1 \
    --note="PickCube-v1, 10 clean demos, the translation-invariant representation with yaw_augmentation=positions (3000 offline steps); the game's defaults, D_E turned as offline; report seeds 3 000 000..., 30 episodes every 5000 of ${GAME_STEPS:-20000} env steps; commands in docs/results/pickcube_yaw_aug_commands.sh (game_positions)." \
    --runs="{\"A0\": \"$G/positions_A0_s{seed}\", \"A1\": \"$G/positions_A1_s{seed}\"}" ;;
  gather_game_positions_long) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_yaw_aug_positions_game_long --h1_against=A1 \
    --note="PickCube-v1, 10 clean demos, the translation-invariant representation with yaw_augmentation=positions (3000 offline steps); the game's defaults, D_E turned as offline; the 10 000-step games of game_positions resumed to the last finished budget (30 000 or 50 000 env steps); report seeds 3 000 000..., 30 episodes every 5000 env steps; commands in docs/results/pickcube_yaw_aug_commands.sh (game_positions_long)." \
    --runs="{\"A0\": \"$G/positions_long_A0_s{seed}\", \"A1\": \"$G/positions_long_A1_s{seed}\"}" ;;
  failure_modes) cks=$(for s in 0 1 2; do printf '%s,' $(learner positions $s)/checkpoints/last/pretrained_model; done
      for p in A0 A1; do for s in 0 1 2; do printf '%s,' $G/positions_long_${p}_s$s/checkpoints/000030000/pretrained_model; done; done)
    .venv/bin/python benchmarks/failure_modes.py --episodes=50 --name=pickcube_yaw_aug_failure_modes --checkpoints="[${cks%,}]" ;;
  failure_scenes) .venv/bin/python - <<'PY'
# Where the positions Learners fail: success by the goal's height and by its horizontal distance from the cube, over the
# tuning episodes of failure_modes (each checkpoint x the same 50 scenes).
import json, numpy as np, matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
r = json.load(open("docs/results/pickcube_yaw_aug_failure_modes.json"))
groups = {"offline (seeds 0-2)": [k for k in r["checkpoints"] if "/games/" not in k],
          "A0 at 30k": [k for k in r["checkpoints"] if "_A0_" in k], "A1 at 30k": [k for k in r["checkpoints"] if "_A1_" in k]}
scenes = [e["scene"] for e in next(iter(r["checkpoints"].values()))["episodes"]]
low = np.array([s["goal_m"][2] < 0.1 for s in scenes]); far = np.array([s["goal_horizontal_distance_m"] > 0.07 for s in scenes])
cells = {"goal high (z >= 0.1 m)": ~low, "goal low, near the cube (<= 7 cm)": low & ~far, "goal low, far (> 7 cm)": low & far}
out = {"episodes": len(scenes), "seed": r["seed"], "cells": {k: int(v.sum()) for k, v in cells.items()}, "success": {}}
for g, keys in groups.items():
    won = np.array([[e["success"] for e in r["checkpoints"][k]["episodes"]] for k in keys], dtype=float)
    out["success"][g] = {c: round(float(won[:, m].mean()), 3) for c, m in cells.items()}
    out["success"][g]["all"] = round(float(won.mean()), 3)
    after = [e for k in keys for e in r["checkpoints"][k]["episodes"] if not e["success"]]
    out["success"][g]["failures_after_grasping"] = f"{sum(e['grasped'] for e in after)} of {len(after)}"
json.dump(out, open("docs/results/pickcube_yaw_aug_failure_scenes.json", "w"), indent=2)
fig, ax = plt.subplots(figsize=(6, 3.3))
x = np.arange(len(cells))
for i, g in enumerate(groups):
    ax.bar(x + (i - 1) * 0.27, [out["success"][g][c] * 100 for c in cells], 0.27, label=g)
ax.set_xticks(x, [f"{c}\n({out['cells'][c]} scenes)" for c in cells], fontsize=7)
ax.set_ylim(0, 100); ax.set_ylabel("success_once (%)"); ax.grid(alpha=0.3, axis="y"); ax.legend(fontsize=7)
ax.set_title("PickCube-v1 from 10 demos (positions): success by scene, 50 tuning seeds from 1e6", fontsize=8)
fig.tight_layout(); fig.savefig("docs/results/pickcube_yaw_aug_failure_scenes.png", dpi=120)
print(json.dumps(out, indent=1))
PY
  ;;
  curve_probe) run_queue c50 probe_positions_n25_s0 probe_positions_n50_s0 ;;
  curve_report) run_queue c50 report_positions_n25_s0 report_positions_n25_s1 report_positions_n25_s2 \
    report_positions_n50_s0 report_positions_n50_s1 report_positions_n50_s2 ;;
  gather_curve_report) .venv/bin/python - <<'PY'
import json, os, numpy as np
rows = {}
for n in (25, 50):
    runs = [f"outputs/yaw_aug/report_positions_n{n}_s{s}/summary.json" for s in (0, 1, 2)]
    if not all(os.path.exists(r) for r in runs):
        continue
    runs = [json.load(open(r)) for r in runs]
    rows[str(n)] = {k: {"mean": float(np.mean([r[k] for r in runs])), "std": float(np.std([r[k] for r in runs])),
                        "per_seed": [r[k] for r in runs]} for k in ("success_once", "success_at_end")}
    rows[str(n)]["train_s"] = [r["train_s"] for r in runs]
out = {"task": "PickCube-v1", "dataset": "outputs/datasets/pickcube_50 (50 clean demos, magic-collect --seed=0 --workers=2; the first N used)",
       "recipe": "--policy.absolute_xy=false --policy.state_columns=[7,8] --policy.yaw_augmentation=positions, 3000 steps, one thread",
       "training_seeds": [0, 1, 2], "eval_seed": 3000000, "eval_episodes": 50,
       "ten_demos_same_recipe_report_seeds": 0.887,
       "command": "bash docs/results/pickcube_yaw_aug_commands.sh curve_report (two lanes)", "num_demos": rows}
json.dump(out, open("docs/results/pickcube_yaw_aug_curve_report.json", "w"), indent=2)
for n, r in rows.items():
    print(n, {k: (round(v["mean"] * 100, 1), round(v["std"] * 100, 1), v["per_seed"]) for k, v in r.items() if k.startswith("success")})
PY
  ;;
  probe) run_queue tune_positions6k_s0 P_A0_s0 P_A1_s0 ;;
  stack_probe) run_queue stack10_none_s0 stack10_positions_s0 ;;
  heldout) run_queue c10 positions_s3 rigid_s3 positions_s4 rigid_s4 positions_s5 rigid_s5 ;;
  gather_offline) .venv/bin/python - <<'PY'
import json, numpy as np, matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import os
seeds = [int(v) for v in os.environ.get("SEEDS", "0 1 2").split()]
heldout = seeds[0] >= 3
modes, rows = (["positions", "rigid"] if heldout else ["none", "positions", "rigid"]), {}
for m in modes:
    runs = [json.load(open(f"outputs/yaw_aug/{m}_s{s}/summary.json")) for s in seeds]
    rows[m] = {k: {"mean": float(np.mean([r[k] for r in runs])), "std": float(np.std([r[k] for r in runs])),
                   "per_seed": [r[k] for r in runs]} for k in ("success_once", "success_at_end")}
    rows[m]["steps"], rows[m]["train_s"] = [r["steps"] for r in runs], [r["train_s"] for r in runs]
out = {"task": "PickCube-v1", "dataset": "outputs/datasets/pickcube_10 (10 clean demos, collection seed 0)",
       "steps": 3000, "seeds": seeds, "eval_episodes": 50, "eval_seed": 5000000 if heldout else 3000000,
       "recipe": "--policy.absolute_xy=false --policy.state_columns=[7,8] --policy.yaw_augmentation=<mode>",
       "tuning": {"seed": 0, "eval_seed": 1000000, "positions": 0.78, "rigid": 0.80, "none (2026-12-16)": 0.38},
       "command": "bash docs/results/pickcube_yaw_aug_commands.sh " + ("heldout (two lanes), then SEEDS='3 4 5' ... gather_offline"
                   if heldout else "offline (two lanes), then ... gather_offline"),
       "modes": rows}
name = "pickcube_yaw_aug_heldout" if heldout else "pickcube_yaw_aug_offline"
json.dump(out, open(f"docs/results/{name}.json", "w"), indent=2)
fig, ax = plt.subplots(figsize=(5, 3.3))
x = np.arange(len(modes))
for i, k in enumerate(("success_once", "success_at_end")):
    ax.bar(x + (i - 0.5) * 0.38, [rows[m][k]["mean"] * 100 for m in modes], 0.38,
           yerr=[rows[m][k]["std"] * 100 for m in modes], capsize=4, label=k)
    for j, m in enumerate(modes):
        ax.scatter([x[j] + (i - 0.5) * 0.38] * len(seeds), [v * 100 for v in rows[m][k]["per_seed"]], color="k", s=8, zorder=3)
ax.set_xticks(x, modes, fontsize=9); ax.set_xlabel("--policy.yaw_augmentation", fontsize=8)
ax.set_ylim(0, 100); ax.set_ylabel("success (%)"); ax.grid(alpha=0.3, axis="y"); ax.legend(fontsize=8)
ax.set_title(f"PickCube-v1 offline from 10 demos, 3000 steps, training seeds {seeds} x 50 unseen episodes from "
             f"{out['eval_seed']:.0e}", fontsize=7)
fig.tight_layout(); fig.savefig(f"docs/results/{name}.png", dpi=120)
for m in modes:
    print(m, {k: (round(v["mean"] * 100, 1), round(v["std"] * 100, 1), v["per_seed"]) for k, v in rows[m].items() if k.startswith("success")})
PY
  ;;
  game) run_queue G_A0_s0 G_A1_s0 G_A0_s1 G_A1_s1 G_A0_s2 G_A1_s2 ;;
  gather_game) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_yaw_aug_game --h1_against=A1 \
    --note="PickCube-v1, 10 clean demos, the translation-invariant representation with yaw_augmentation=rigid (3000 offline steps); the game's defaults, D_E turned as offline; report seeds 3 000 000..., 30 episodes every 5000 env steps; commands in docs/results/pickcube_yaw_aug_commands.sh (game)." \
    --runs="{\"A0\": \"$G/A0_s{seed}\", \"A1\": \"$G/A1_s{seed}\"}" ;;
  *) echo "usage: $0 offline|gather_offline|game|gather_game" >&2; exit 2 ;;
esac
