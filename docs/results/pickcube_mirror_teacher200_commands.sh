#!/bin/bash
# issue 10, 2026-12-24 (fifth session): H1 where the Teacher knows more than the Learner. From 5 demos the mirror
# Learners reach 82 % and the game has room (pickcube_mirror_commands.sh few_report / few_fine), but A0's Teacher,
# fitted on the same 5 demos, adds nothing (100 fresh scenes at 20k: A0 83.7 +- 2.6 against A1 85.7 +- 2.9). Here the
# same Learners (rebuilt: the first 5 of the clean 10 demos, positions + mirror, 3000 offline steps, training seeds
# 0-2) get a frozen Teacher trained with the same flags on 200 clean demos (benchmarks/transplant_teacher.py;
# --teacher_lr=0, so the game's Teacher updates on D_E cannot pull it back to the 5), and play
#   A0_t200:    A0 at the game's defaults (the agreement coupling) with that Teacher,
#   A0dir_t200: A0_dir_outcome_sceptical (the Teacher's direction in the actor, the outcome coupling) with it,
#   A1:         no Teacher, on the same Learners,
# D_E the same 5 demos mirrored and turned as offline, ${GAME_STEPS:-10000} env steps, 30 report episodes (3 000 000...)
# every 5000; then the Learners and the games' last checkpoints on 100 fresh scenes (7 000 000...,
# benchmarks/failure_modes.py). From the repository root, two lanes (copy this file and the lib first if you will
# edit the tree while it runs):
#   bash docs/results/pickcube_mirror_teacher200_commands.sh run & bash docs/results/pickcube_mirror_teacher200_commands.sh run &
#   bash docs/results/pickcube_mirror_teacher200_commands.sh gather
# (the committed pickcube_mirror_t200_game.json was gathered while the games stood at 10k; after `extend`, gather reads
# them at 10k with --up_to: the same curves, beta and the trial's counts as logged by then, within one or two episodes)
# The direction preset and A1 resumed to 20 000 env steps (two lanes; the 10k checkpoints and figures stay), then
# gathered for the seeds that finished (SEEDS, default [0,1]: the session had time for those):
#   bash docs/results/pickcube_mirror_teacher200_commands.sh extend & bash docs/results/pickcube_mirror_teacher200_commands.sh extend &
#   bash docs/results/pickcube_mirror_teacher200_commands.sh gather_extend
# A Teacher from 50 noisy_high demos (1 cm / 0.1 rad noise on every executed command, success-filtered) in place of the
# 200 clean ones, the same Learners and preset (A1 shared with the run above), then its games read at 10k:
#   bash docs/results/pickcube_mirror_teacher200_commands.sh noisy & bash docs/results/pickcube_mirror_teacher200_commands.sh noisy &
#   bash docs/results/pickcube_mirror_teacher200_commands.sh gather_noisy; bash docs/results/pickcube_mirror_teacher200_commands.sh gather
# and its count-matched control, a Teacher from the first 50 of the 200 clean demos (gather_noisy and gather show it too):
#   bash docs/results/pickcube_mirror_teacher200_commands.sh clean50 & bash docs/results/pickcube_mirror_teacher200_commands.sh clean50 &
# extend also puts the 20k checkpoints of all three seeds on the 100 fresh scenes (fresh_*_20k), which gather adds to
# pickcube_mirror_t200_fresh.json; SEEDS=[0,1,2] gather_extend then gives the 20k chart over three seeds.
source docs/results/pickcube_n10_lib.sh  # collect, waitfor, run_queue, OMP_NUM_THREADS=1, D
C=outputs/mirror_t200/claims G=outputs/mirror_t200/games M=outputs/mirror_t200
mkdir -p $C $G
STEPS=${GAME_STEPS:-10000}
train_mirror() {  # out dataset num_demos seed eval_episodes: the mirror recipe of pickcube_mirror_commands.sh
  [ -f $1/summary.json ] && return
  rm -rf $1
  .venv/bin/magic-train --dataset_root=$D/$2 --num_demos=$3 --output_dir=$1 --steps=3000 --num_threads=1 --seed=$4 \
    --task=PickCube-v1 --eval_episodes=$5 --eval_seed=3000000 --progress=false --policy.absolute_xy=false \
    '--policy.state_columns=[7,8]' --policy.yaw_augmentation=positions --policy.mirror_augmentation=true \
    > outputs/logs/mirror_t200_$(basename $1).log 2>&1
}
ckpt() { case $1 in A1) echo $M/learner_s$2/checkpoints/last/pretrained_model ;; A0dir_nh) echo $M/ckpt_nh_s$2 ;; A0dir_t50) echo $M/ckpt_t50_s$2 ;;
               *) echo $M/ckpt_t200_s$2 ;; esac; }
play() {  # name seed [env_steps]: the game into $G/<name>_s<seed>; with env_steps, that game resumed to them (its
  # checkpoint holds the buffers, the players and the RNG)
  local out=$G/$1_s$2 extra=() steps=${3:-$STEPS} resume=()
  if [ -n "$3" ]; then
    [ "$(.venv/bin/python -c "import json; print(json.load(open('$out/summary.json'))['env_steps'] >= $3)")" = True ] && return
    resume=(--resume=true)
  else
    [ -f $out/summary.json ] && return
    rm -rf $out
  fi
  case $1 in A0_t200) extra=(--preset=A0 --teacher_lr=0) ;;
             A0dir_t200|A0dir_nh|A0dir_t50) extra=(--preset=A0_dir_outcome_sceptical --teacher_lr=0) ;;
             A1) extra=(--preset=A1) ;; esac
  .venv/bin/magic-finetune --policy.path=$(ckpt $1 $2) --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=5 --eval_episodes=30 --rerun=off --progress=false --env_steps=$steps --eval_freq=5000 \
    --eval_seed=3000000 --seed=$2 "${extra[@]}" "${resume[@]}" --output_dir=$out > outputs/logs/mirror_t200_game_$1_s$2_$steps.log 2>&1
}
fresh() {  # name: 100 fresh scenes (7e6) for seeds 0-2 of the Learners (offline), of a game's last checkpoint
  # (<game>) or of its first checkpoint after 5000 env steps (<game>_5k)
  [ -f $M/fresh/$1.json ] || .venv/bin/python benchmarks/failure_modes.py --episodes=100 --seed=7000000 \
    --output_dir=$M/fresh --name=$1 --checkpoints="[$(for s in 0 1 2; do
      case $1 in offline) printf '%s,' $M/learner_s$s/checkpoints/last/pretrained_model ;;
                 *_5k) printf '%s,' $(ls -d $G/${1%_5k}_s$s/checkpoints/0000050* | head -1)/pretrained_model ;;
                 *_20k) printf '%s,' $G/${1%_20k}_s$s/checkpoints/000020000/pretrained_model ;;
                 *) printf '%s,' $G/$1_s$s/checkpoints/$(printf %09d $STEPS)/pretrained_model ;; esac; done | sed 's/,$//')]" \
    > outputs/logs/mirror_t200_fresh_$1.log 2>&1
}
job() {
  local s=${1##*_s}
  case $1 in
    c10) collect pickcube_10 10 ;;
    c200) collect pickcube_200 200 ;;
    cnh50) collect pickcube_nh50 50 --variant=noisy_high --hold_steps=0 ;;
    learner_s*) train_mirror $M/$1 pickcube_10 5 $s 50 ;;
    teacher200_s*) train_mirror $M/$1 pickcube_200 200 $s 0 ;;
    teachernh_s*) train_mirror $M/$1 pickcube_nh50 50 $s 0 ;;
    teacher50_s*) train_mirror $M/$1 pickcube_200 50 $s 0 ;;
    ckpt_t50_s*) [ -d $M/ckpt_t50_s$s ] || .venv/bin/python benchmarks/transplant_teacher.py \
      --learner=$M/learner_s$s/checkpoints/last/pretrained_model \
      --teacher=$M/teacher50_s$s/checkpoints/last/pretrained_model --output=$M/ckpt_t50_s$s \
      > outputs/logs/mirror_t200_transplant_t50_s$s.log 2>&1 ;;
    ckpt_nh_s*) [ -d $M/ckpt_nh_s$s ] || .venv/bin/python benchmarks/transplant_teacher.py \
      --learner=$M/learner_s$s/checkpoints/last/pretrained_model \
      --teacher=$M/teachernh_s$s/checkpoints/last/pretrained_model --output=$M/ckpt_nh_s$s \
      > outputs/logs/mirror_t200_transplant_nh_s$s.log 2>&1 ;;
    ckpt_t200_s*) [ -d $M/ckpt_t200_s$s ] || .venv/bin/python benchmarks/transplant_teacher.py \
      --learner=$M/learner_s$s/checkpoints/last/pretrained_model \
      --teacher=$M/teacher200_s$s/checkpoints/last/pretrained_model --output=$M/ckpt_t200_s$s \
      > outputs/logs/mirror_t200_transplant_s$s.log 2>&1 ;;
    A0_t200_s*|A0dir_t200_s*|A0dir_nh_s*|A0dir_t50_s*|A1_s*) play ${1%_s*} $s ;;
    X20000_*) m=${1#X20000_}; play ${m%_s*} $s 20000 ;;
    fresh_*) fresh ${1#fresh_} ;;
    *) echo "no job named $1" >&2; return 2 ;;
  esac
}
deps() {
  local s=${1##*_s}
  case $1 in
    learner_s*) echo c10 ;;
    teacher200_s*) echo c200 ;;
    teachernh_s*) echo cnh50 ;;
    ckpt_nh_s*) echo learner_s$s teachernh_s$s ;;
    A0dir_nh_s*) echo ckpt_nh_s$s ;;
    teacher50_s*) echo c200 ;;
    ckpt_t50_s*) echo learner_s$s teacher50_s$s ;;
    A0dir_t50_s*) echo ckpt_t50_s$s ;;
    ckpt_t200_s*) echo learner_s$s teacher200_s$s ;;
    A1_s*) echo learner_s$s ;;
    A0_t200_s*|A0dir_t200_s*) echo ckpt_t200_s$s ;;
    fresh_offline) echo learner_s0 learner_s1 learner_s2 ;;
    fresh_*_20k) m=${1#fresh_}; m=${m%_20k}; echo X20000_${m}_s0 X20000_${m}_s1 X20000_${m}_s2 ;;
    fresh_*) m=${1#fresh_}; m=${m%_5k}; echo ${m}_s0 ${m}_s1 ${m}_s2 ;;
    X20000_*) echo ${1#X20000_} ;;
  esac
}
case $1 in
  run) run_queue c10 c200 learner_s0 teacher200_s0 learner_s1 teacher200_s1 learner_s2 teacher200_s2 \
    ckpt_t200_s0 ckpt_t200_s1 ckpt_t200_s2 A0dir_t200_s0 A1_s0 A0dir_t200_s1 A1_s1 A0dir_t200_s2 A1_s2 \
    fresh_offline A0_t200_s0 A0_t200_s1 A0_t200_s2 fresh_A0dir_t200 fresh_A1 fresh_A0_t200 fresh_A0dir_t200_5k \
    fresh_A1_5k ;;
  noisy) run_queue cnh50 teachernh_s0 teachernh_s1 teachernh_s2 ckpt_nh_s0 ckpt_nh_s1 ckpt_nh_s2 A0dir_nh_s0 A0dir_nh_s1 \
    A0dir_nh_s2 fresh_A0dir_nh fresh_A0dir_nh_5k ;;
  clean50) run_queue teacher50_s0 teacher50_s1 teacher50_s2 ckpt_t50_s0 ckpt_t50_s1 ckpt_t50_s2 A0dir_t50_s0 A0dir_t50_s1 \
    A0dir_t50_s2 fresh_A0dir_t50 ;;
  extend) run_queue X20000_A0dir_t200_s0 X20000_A0dir_t200_s1 X20000_A0dir_t200_s2 X20000_A1_s0 X20000_A1_s1 X20000_A1_s2 \
    fresh_A0dir_t200_20k fresh_A1_20k ;;
  gather_extend) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1]}" --name=pickcube_mirror_t200_game_20k \
    --h1_against=A1 --note="The games of pickcube_mirror_t200_game.json (the direction preset with the frozen 200-demo Teacher, and A1) resumed to 20 000 env steps (step extend); seeds ${SEEDS:-[0,1]}; 30 report episodes every 5000." \
    --runs="{\"A0_dir_outcome_sceptical (200-demo Teacher)\": \"$G/A0dir_t200_s{seed}\", \"A1\": \"$G/A1_s{seed}\"}" ;;
  gather_noisy) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_mirror_nh_game \
    --up_to=10000 --h1_against=A1 --note="The 5-demo mirror Learners of pickcube_mirror_t200_game.json with a frozen Teacher trained with the same flags on 50 noisy_high demos (step noisy), the direction preset; beside the 200-demo Teacher's game and A1 on the same Learners, read at 10 000 env steps; report seeds 3 000 000..., 30 episodes every 5000." \
    --runs="{\"A0_dir_outcome_sceptical (50 noisy_high demos' Teacher)\": \"$G/A0dir_nh_s{seed}\", \"A0_dir_outcome_sceptical (50 clean demos' Teacher)\": \"$G/A0dir_t50_s{seed}\", \"A0_dir_outcome_sceptical (200-demo Teacher)\": \"$G/A0dir_t200_s{seed}\", \"A1\": \"$G/A1_s{seed}\"}" ;;
  gather) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_mirror_t200_game --up_to=10000 \
    --h1_against=A1 --note="PickCube-v1, the first 5 of the 10 clean demos, the mirror recipe (3000 offline steps, training seeds 0-2); A0 and A0_dir_outcome_sceptical with a frozen Teacher trained with the same flags on 200 clean demos (--teacher_lr=0), A1 on the same Learners; D_E the 5 demos; report seeds 3 000 000..., 30 episodes every 5000 env steps; commands in docs/results/pickcube_mirror_teacher200_commands.sh (run)." \
    --runs="{\"A0_dir_outcome_sceptical (200-demo Teacher)\": \"$G/A0dir_t200_s{seed}\", \"A0 (200-demo Teacher)\": \"$G/A0_t200_s{seed}\", \"A1\": \"$G/A1_s{seed}\"}"
    .venv/bin/python - <<'PY'
import json, os
import numpy as np
M = "outputs/mirror_t200/fresh"
out = {"task": "PickCube-v1", "demos": 5, "episodes": 100, "eval_seed": 7000000, "seeds": [0, 1, 2],
       "command": "bash docs/results/pickcube_mirror_teacher200_commands.sh run (two lanes), then ... gather", "groups": {}}
for name in ("offline", "A1_5k", "A0dir_t200_5k", "A0dir_nh_5k", "A1", "A0_t200", "A0dir_t200", "A0dir_nh", "A0dir_t50", "A1_20k",
             "A0dir_t200_20k"):
    if not os.path.exists(f"{M}/{name}.json"):
        continue
    d = json.load(open(f"{M}/{name}.json"))
    per = [{"checkpoint": ck, "success_once": float(np.mean([e["success"] for e in run["episodes"]]))}
           for ck, run in d["checkpoints"].items()]
    sr = [p["success_once"] for p in per]
    out["groups"][name] = {"success_once_mean": float(np.mean(sr)), "success_once_std": float(np.std(sr)), "per_seed": per}
    print(name, round(100 * np.mean(sr), 1), "+-", round(100 * np.std(sr), 1), [p["success_once"] for p in per])
json.dump(out, open("docs/results/pickcube_mirror_t200_fresh.json", "w"), indent=2)
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
names = list(out["groups"])
labels = {"offline": "offline", "A1_5k": "A1 5k", "A0dir_t200_5k": "A0_dir_outcome\n_sceptical 5k", "A1": "A1 10k",
          "A0_t200": "A0 10k", "A0dir_t200": "A0_dir_outcome\n_sceptical 10k", "A1_20k": "A1 20k",
          "A0dir_t200_20k": "A0_dir_outcome\n_sceptical 20k", "A0dir_nh_5k": "noisy Teacher\n5k",
          "A0dir_nh": "noisy Teacher\n10k", "A0dir_t50": "50 clean demos'\nTeacher 10k"}
fig, ax = plt.subplots(figsize=(1.4 * len(names) + 0.6, 3.4))
g = [out["groups"][n] for n in names]
ax.bar(range(len(names)), [x["success_once_mean"] * 100 for x in g], yerr=[x["success_once_std"] * 100 for x in g], capsize=4,
       color=["grey" if n == "offline" else "C1" if n.startswith("A1") else "C4" if n.startswith("A0dir_nh") else
              "C5" if n.startswith("A0dir_t50") else
              "C0" if n.startswith("A0dir") else "C2" for n in names])
for i, x in enumerate(g):
    ax.scatter([i] * len(x["per_seed"]), [p["success_once"] * 100 for p in x["per_seed"]], color="k", s=10, zorder=3)
ax.axhline(95, color="r", lw=0.8, ls="--"); ax.set_ylim(60, 100.5); ax.set_ylabel("success_once (%)"); ax.grid(alpha=0.3, axis="y")
ax.set_xticks(range(len(names)), [labels[n] for n in names], fontsize=7)
ax.set_title("PickCube-v1 from 5 demos (mirror Learners), A0 with a frozen Teacher from 200 clean (blue), 50 noisy_high "
             "(purple) or 50 clean (brown) demos\n3 seeds x 100 fresh scenes from 7e6", fontsize=8)
fig.tight_layout(); fig.savefig("docs/results/pickcube_mirror_t200_fresh.png", dpi=120)
PY
  ;;
  *) echo "usage: $0 run|gather|extend|gather_extend|noisy|clean50|gather_noisy" >&2; exit 2 ;;
esac
