#!/bin/bash
# issue 10, 2026-12-21 (fourth session): PushCube-v1 and PullCube-v1 from 10 demos, offline and then the game (A0 vs A1);
# StackCube-v1 from 100 demos (seeds 0-2), the game's gain for A0 and A1.
# Push / pull: the recipe of PickCube's 10-demo games (pickcube_n10_lib.sh): 10 clean demos (collection seed 0), the
# translation-invariant representation (--policy.absolute_xy=false, the gripper's two finger columns only), 3000 offline
# steps per training seed, evaluated on 50 report seeds 3 000 000...; then A0 (the Learner's own Teacher, training) and
# A1 (no Teacher) for $GAME_STEPS env steps, 30 report episodes every 2500. Stack: 100 demos and the default
# representation, as docs/results/stackcube_demo_curve.json (84 % there).
# Two lanes share one queue, from the repository root (copy the file first if you will edit it while it runs):
#   bash docs/results/cubes_n10_commands.sh run & bash docs/results/cubes_n10_commands.sh run &
#   bash docs/results/cubes_n10_commands.sh stack & bash docs/results/cubes_n10_commands.sh stack &
#   bash docs/results/cubes_n10_commands.sh gather
# The issue's StackCube figure, the gain over 50 000 env steps (2026-12-23): A0 and A1 from seed 0's 100-demo checkpoint
# at the game's defaults (distill_weight 300, the coupling's VJP through one Muscle pass, the checkpoint's critic
# gradient parts), 30 report episodes every 10 000 env steps; seeds 1 and 2 follow in the same queue:
#   bash docs/results/cubes_n10_commands.sh stack_long & bash docs/results/cubes_n10_commands.sh stack_long &
#   bash docs/results/cubes_n10_commands.sh gather_long   (seeds 0-2; STACK_SEEDS='[0,1]' for a subset)
# The offline StackCube checkpoints rebuilt for those games reached less than the 2026-12-21 builds; the same seeds
# trained at the full-batch update settings (before 19956e7's cheaper update) side by side:
#   bash docs/results/cubes_n10_commands.sh stack_full_batch   (SEEDS='0 1 2' by default), then ... gather_stack_offline
# The same two settings at equal wall clock (300 s of training per seed, one core each, both lanes at once), which is
# what the cheaper update was chosen for (PickCube's pickcube_{cheap,full}_update_demo_curve.json):
#   bash docs/results/cubes_n10_commands.sh stack_budget cheap & bash docs/results/cubes_n10_commands.sh stack_budget full &
# Is the coupling too sceptical on StackCube (beta 0.06)? A0_beta1 (beta = 1 everywhere) from the same checkpoints:
#   bash docs/results/cubes_n10_commands.sh stack_beta1 0 & bash docs/results/cubes_n10_commands.sh stack_beta1 1 &
#   bash docs/results/cubes_n10_commands.sh gather_beta1   (BETA1_SEEDS='[0,1]' by default)
source docs/results/pickcube_n10_lib.sh  # waitfor, run_queue (its O, D, collect, game are PickCube's and unused here)
C=outputs/cubes_n10/claims G=outputs/cubes_n10/games
mkdir -p $C $G
task_of() { case $1 in push*) echo PushCube-v1 ;; pull*) echo PullCube-v1 ;; stack*) echo StackCube-v1 ;; esac; }
demos_of() { case $1 in stack*) echo 100 ;; *) echo 10 ;; esac; }
collect_demos() {  # t: clean demos (collection seed 0)
  local n=$(demos_of $1)
  [ -d $D/${1}_$n/meta ] || .venv/bin/magic-collect --task=$(task_of $1) --num_demos=$n --workers=1 --seed=0 \
    --output=$D/${1}_$n --repo_id=local/${1}_$n --progress=false > outputs/logs/collect_${1}_$n.log 2>&1
}
learner() { echo outputs/cubes_n10/learner_$1_s$2; }
train_learner() {  # t seed [out extra...]: the offline checkpoint (into out, by default learner t seed), evaluated on the
  # 50 report seeds; extra flags go to magic-train
  local out=${3:-$(learner $1 $2)} n=$(demos_of $1) representation=(--policy.absolute_xy=false '--policy.state_columns=[7,8]')
  [ $1 = stack ] && representation=()  # the default, as stackcube_demo_curve.json
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-train --dataset_root=$D/${1}_$n --num_demos=$n --output_dir=$out --steps=3000 --num_threads=1 \
    --seed=$2 --task=$(task_of $1) --eval_episodes=50 --eval_seed=3000000 --progress=false \
    "${representation[@]}" "${@:4}" > outputs/logs/train_cubes_${out##*/learner_}.log 2>&1
}
play() {  # t preset seed
  local out=$G/$1_$2_s$3
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$(learner $1 $3)/checkpoints/last/pretrained_model --env.task=$(task_of $1) \
    --dataset_root=$D/${1}_$(demos_of $1) --dataset_repo_id=local/${1}_$(demos_of $1) --num_demos=$(demos_of $1) \
    --eval_episodes=30 --rerun=off \
    --progress=false --env_steps=${GAME_STEPS:-5000} --eval_freq=2500 --eval_seed=3000000 --preset=$2 --seed=$3 \
    --critic_gradient_parts=translation_gripper --output_dir=$out > outputs/logs/cubes_$1_$2_s$3.log 2>&1
}
# The offline update's settings before 19956e7's cheaper update: the Teacher and the distillation on every row, the
# coupling's VJP through the whole Muscle unroll
FULL_BATCH=(--policy.teacher_batch_size=null --policy.distill_batch_size=null --policy.coupling_flow_steps=null)
train_full_batch() {  # seed: train_learner's StackCube run at the full-batch update settings
  train_learner stack $1 outputs/cubes_n10/learner_stack_full_s$1 "${FULL_BATCH[@]}"
}
play_long() {  # preset seed: $LONG_STEPS (50 000) env steps at the game's defaults
  local out=$G/stack_long_$1_s$2
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --policy.path=$(learner stack $2)/checkpoints/last/pretrained_model --env.task=StackCube-v1 \
    --dataset_root=$D/stack_100 --dataset_repo_id=local/stack_100 --num_demos=100 --eval_episodes=30 --rerun=off \
    --progress=false --env_steps=${LONG_STEPS:-50000} --eval_freq=10000 --eval_seed=3000000 --preset=$1 --seed=$2 \
    --output_dir=$out > outputs/logs/cubes_stack_long_$1_s$2.log 2>&1
}
job() {
  case $1 in
    G_*) play_long $(echo $1 | cut -d_ -f2) $(echo $1 | cut -d_ -f3) ;;
    c_*) collect_demos ${1#c_} ;;
    l_*) train_learner $(echo $1 | cut -d_ -f2) $(echo $1 | cut -d_ -f3) ;;
    g_*) play $(echo $1 | cut -d_ -f2) $(echo $1 | cut -d_ -f3) $(echo $1 | cut -d_ -f4) ;;
  esac
}
deps() {
  case $1 in
    l_*) echo c_$(echo $1 | cut -d_ -f2) ;;
    g_*) echo l_$(echo $1 | cut -d_ -f2)_$(echo $1 | cut -d_ -f4) ;;
    G_*) echo l_stack_$(echo $1 | cut -d_ -f3) ;;
  esac
}
if [ "$1" = run ]; then
  run_queue c_push c_pull l_push_0 l_pull_0 l_push_1 l_pull_1 l_push_2 l_pull_2 \
    g_push_A0_0 g_push_A1_0 g_pull_A0_0 g_pull_A1_0 g_push_A0_1 g_push_A1_1 g_pull_A0_1 g_pull_A1_1 \
    g_push_A0_2 g_push_A1_2 g_pull_A0_2 g_pull_A1_2
fi
if [ "$1" = stack ]; then  # seed 0 first (one lane), then seeds 1 and 2 (two lanes)
  run_queue c_stack l_stack_0 g_stack_A0_0 g_stack_A1_0 l_stack_1 l_stack_2 g_stack_A0_1 g_stack_A1_1 g_stack_A0_2 \
    g_stack_A1_2
fi
if [ "$1" = stack_long ]; then  # seed 0's A0 and A1 side by side, then seeds 1 and 2
  run_queue c_stack l_stack_0 G_A0_0 G_A1_0 l_stack_1 l_stack_2 G_A0_1 G_A1_1 G_A0_2 G_A1_2
fi
if [ "$1" = gather_long ]; then
  .venv/bin/python benchmarks/gather_games.py --seeds="${STACK_SEEDS:-[0,1,2]}" --name=stackcube_n100_game_50k --h1_against=A1 \
    --note="StackCube-v1, 100 clean demos, the default representation (3000 offline steps); the game's defaults; report seeds 3 000 000..., 30 episodes every 10 000 of ${LONG_STEPS:-50000} env steps; commands in docs/results/cubes_n10_commands.sh (stack_long)." \
    --runs="{\"A0\": \"$G/stack_long_A0_s{seed}\", \"A1\": \"$G/stack_long_A1_s{seed}\"}"
fi
if [ "$1" = stack_beta1 ]; then  # $2 seed: A0_beta1 (the Teacher's reward trusted everywhere) over the same 50 000 steps
  play_long A0_beta1 $2
fi
if [ "$1" = gather_beta1 ]; then
  .venv/bin/python benchmarks/gather_games.py --seeds="${BETA1_SEEDS:-[0,1]}" --name=stackcube_n100_game_50k_beta1 --h1_against=A1 \
    --note="StackCube-v1 as stackcube_n100_game_50k (the same checkpoints, evaluation seeds and game defaults), with A0_beta1: beta = 1 at every state; commands in docs/results/cubes_n10_commands.sh (stack_beta1)." \
    --runs="{\"A0_beta1\": \"$G/stack_long_A0_beta1_s{seed}\", \"A0\": \"$G/stack_long_A0_s{seed}\", \"A1\": \"$G/stack_long_A1_s{seed}\"}"
fi
if [ "$1" = stack_full_batch ]; then
  for seed in ${SEEDS:-0 1 2}; do train_full_batch $seed; done
fi
if [ "$1" = stack_budget ]; then  # $2 cheap | full: 300 s of training per seed, one core each; run both lanes at once
  case "$2" in
    cheap) flags='[]' ;;
    full) flags="[$(IFS=,; echo "${FULL_BATCH[*]}")]" ;;
    *) echo "stack_budget takes cheap or full; got '$2'" >&2; exit 2 ;;
  esac
  .venv/bin/python benchmarks/demo_curve.py --dataset_root=$D/stack_100 --task=StackCube-v1 --num_demos='[100]' \
    --seeds='[0,1,2]' --steps=null --budget_s=300 --num_threads=1 --eval_episodes=50 --eval_seed=3000000 \
    --name=stackcube_${2}_update --magic_args="$flags" > outputs/logs/stack_budget_$2.log 2>&1
fi
if [ "$1" = gather_stack_offline ]; then
  .venv/bin/python - <<'PY'
import json, pathlib, statistics
rows = {}
for label, pattern in (("cheaper update (the default since 19956e7)", "learner_stack_s*"),
                       ("full-batch update", "learner_stack_full_s*")):
    runs = sorted(pathlib.Path("outputs/cubes_n10").glob(f"{pattern}/summary.json"))
    got = [json.loads(r.read_text()) for r in runs]
    rows[label] = {"seeds": [int(r.parent.name.rsplit("_s", 1)[1]) for r in runs], "train_s": [g["train_s"] for g in got]}
    for key in ("success_once", "success_at_end"):
        v = [g[key] for g in got]
        rows[label][key] = {"mean": statistics.mean(v), "std": statistics.pstdev(v), "per_seed": v}
    print(f"{label}: success_once {rows[label]['success_once']['per_seed']}, at_end {rows[label]['success_at_end']['per_seed']}")
out = {"what": "StackCube-v1, 100 clean demos (collection seed 0), magic-train 3000 steps, 1 thread, the default "
               "representation, 50 report seeds 3 000 000...; the full-batch row adds --policy.teacher_batch_size=null "
               "--policy.distill_batch_size=null --policy.coupling_flow_steps=null",
       "command": "bash docs/results/cubes_n10_commands.sh stack_long (its l_stack_* jobs), stack_full_batch, "
                  "gather_stack_offline", "rows": rows,
       "earlier": "docs/results/cubes_offline.json (2026-12-21, before 19956e7): 88 / 84 / 74 % on seeds 0-2"}
pathlib.Path("docs/results/stackcube_offline_update.json").write_text(json.dumps(out, indent=2))
PY
fi
if [ "$1" = gather ]; then
  for t in push pull; do
    .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=${t}cube_n10_game --h1_against=A1 \
      --note="$(task_of $t), 10 clean demos, translation-invariant checkpoints (3000 steps); report seeds 3 000 000..., 30 episodes, ${GAME_STEPS:-5000} env steps; commands in docs/results/cubes_n10_commands.sh." \
      --runs="{\"A0\": \"$G/${t}_A0_s{seed}\", \"A1\": \"$G/${t}_A1_s{seed}\"}"
  done
  .venv/bin/python benchmarks/gather_games.py --seeds="${STACK_SEEDS:-[0,1,2]}" --name=stackcube_n100_game --h1_against=A1 \
    --note="StackCube-v1, 100 clean demos, the default representation (3000 steps); report seeds 3 000 000..., 30 episodes, ${GAME_STEPS:-5000} env steps; commands in docs/results/cubes_n10_commands.sh." \
    --runs="{\"A0\": \"$G/stack_A0_s{seed}\", \"A1\": \"$G/stack_A1_s{seed}\"}"
  .venv/bin/python - <<'PY'  # the offline checkpoints on the 50 report seeds (magic-train's own evaluation)
import json, pathlib, statistics
rows = {}
for t, task in (("push", "PushCube-v1"), ("pull", "PullCube-v1"), ("stack", "StackCube-v1")):
    runs = sorted(pathlib.Path("outputs/cubes_n10").glob(f"learner_{t}_s*/summary.json"))
    if not runs:
        continue
    got = [json.loads(r.read_text()) for r in runs]
    rows[task] = {"num_demos": 100 if t == "stack" else 10, "seeds": [int(r.parent.name.rsplit("_s", 1)[1]) for r in runs],
                  "train_s": [g["train_s"] for g in got], "eval_episodes": got[0]["eval_episodes"],
                  "eval_seed": got[0]["eval_seed"]}
    for key in ("success_once", "success_at_end"):
        v = [g[key] for g in got]
        rows[task][key] = {"mean": statistics.mean(v), "std": statistics.pstdev(v), "per_seed": v}
out = {"what": "offline MAGIC, 3000 steps (magic-train), evaluated on 50 report seeds 3 000 000...; push / pull: "
               "the translation-invariant representation; stack: the default",
       "command": "bash docs/results/cubes_n10_commands.sh run / stack, then gather", "tasks": rows}
pathlib.Path("docs/results/cubes_offline.json").write_text(json.dumps(out, indent=2))
for task, r in rows.items():
    print(f"{task} ({r['num_demos']} demos): success_once {r['success_once']['mean']:.1%} +- {r['success_once']['std']:.1%} "
          f"{r['success_once']['per_seed']}")
PY
fi
