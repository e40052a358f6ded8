#!/bin/bash
# issue 10, 2026-12-20: grad_g Q_task read in translation and gripper only (--critic_gradient_parts=translation_gripper):
# the agreement coupling's cosine and the fql actor's -Q step ignore the critic's rotation gradient, which pointed
# against the expert's on the Learner's states (cosine -0.35, teacher_on_policy_critic_parts.json). Needs the
# checkpoints and transplanted Teachers of pickcube_n10_bad_teacher_commands.sh (steps prep, games, good), whose games
# at the report seeds are the "all parts" baselines. Steps, from the repository root (1 thread each):
#   bash docs/results/pickcube_n10_critic_parts_commands.sh tune            (tuning seeds 1 000 000..., seed 0)
#   bash docs/results/pickcube_n10_critic_parts_commands.sh report & bash ... report   (lanes share one queue)
#   bash docs/results/pickcube_n10_critic_parts_commands.sh beta; bash ... on_policy; bash ... gather
#   (third session) bash ... tune_w4; bash ... report_w4; then beta and gather again
export OMP_NUM_THREADS=1
step=$1 lane=$2
B=outputs/badteacher
L() { echo $B/learner_s$1/checkpoints/last/pretrained_model; }
G=".venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --dataset_root=outputs/datasets/pickcube_10 --dataset_repo_id=local/pickcube_10 --num_demos=10 \
  --eval_episodes=30 --rerun=off --progress=false --env_steps=5000 --eval_freq=2500"
mkdir -p outputs/logs
run() {  # output_dir flags...: skip a finished run, restart an unfinished one
  local out=$1; shift
  [ -f $out/summary.json ] && return
  rm -rf $out
  $G "$@" --output_dir=$out > outputs/logs/$(basename $(dirname $out))_$(basename $out).log 2>&1
}
TG=--critic_gradient_parts=translation_gripper
T=outputs/parts/tune
tune() { run $T/$1 --eval_seed=1000000 --seed=0 "${@:2}"; }
report() {  # name preset ckpt seed extra...: the report seeds, as the bad-Teacher experiment's games
  run outputs/parts/games/$1 --policy.path=$3 --eval_seed=3000000 --preset=$2 --seed=$4 $TG "${@:5}"
}
if [ "$step" = tune ]; then  # against outputs/frames/tune/A1_dec_u2 (pickcube_n10_critic_commands.sh, tune A)
  tune A1_tg --policy.path=$(L 0) --preset=A1 $TG
  tune A0_dir_t200_tg --policy.path=$B/ckpt_t200_s0 --preset=A0_dir --teacher_lr=0 $TG
  tune A0_dir_t200 --policy.path=$B/ckpt_t200_s0 --preset=A0_dir --teacher_lr=0
elif [ "$step" = report ]; then  # one queue: each lane claims the next unclaimed game (mkdir is atomic)
  mkdir -p outputs/parts/claims  # a stopped lane leaves its claim: remove that folder to run the game again
  claim() { mkdir outputs/parts/claims/$1 2>/dev/null; }
  A1() { claim A1_tg_s$1 && report A1_tg_s$1 A1 $(L $1) $1; }
  DIR() { claim A0_dir_$2_tg_s$1 && report A0_dir_$2_tg_s$1 A0_dir $B/ckpt_$2_s$1 $1 --teacher_lr=0; }
  BETA1() { claim A0_dir_beta1_adv_tg_s$1 && report A0_dir_beta1_adv_tg_s$1 A0_dir_beta1 $B/ckpt_adv_s$1 $1 --teacher_lr=0; }
  for s in 0 1 2; do A1 $s; DIR $s t200; DIR $s adv; done
  for s in 0 1 2; do BETA1 $s; done
elif [ "$step" = tune_w4 ]; then  # (third session) the Teacher's direction at weight 4 under the tg coupling
  tune A0_dir_t200_tg_w4 --policy.path=$B/ckpt_t200_s0 --preset=A0_dir --teacher_lr=0 $TG --teacher_direction_weight=4
  tune A0_dir_adv_tg_w4 --policy.path=$B/ckpt_adv_s0 --preset=A0_dir --teacher_lr=0 $TG --teacher_direction_weight=4
elif [ "$step" = report_w4 ]; then
  for s in 0 1 2; do for t in t200 adv; do
    report A0_dir_${t}_tg_w4_s$s A0_dir $B/ckpt_${t}_s$s $s --teacher_lr=0 --teacher_direction_weight=4
  done; done
elif [ "$step" = beta ]; then  # beta's mean over the logged updates after the 200 warm-up ones, per seed (DESIGN.md)
  .venv/bin/python - <<'PY'
import json
for teacher in ("t200", "adv"):
    for label, pattern in (("all parts", "outputs/badteacher/games/A0_dir_%s_s%d"), ("tg", "outputs/parts/games/A0_dir_%s_tg_s%d"),
                           ("tg, weight 4", "outputs/parts/games/A0_dir_%s_tg_w4_s%d")):
        per_seed = []
        for seed in range(3):
            rows = [json.loads(line) for line in open(pattern % (teacher, seed) + "/metrics.jsonl")]
            betas = [r["coupling/beta_mean"] for r in rows if "coupling/beta_mean" in r and r["update"] > 200]
            per_seed.append(round(sum(betas) / len(betas), 3))
        print(teacher, label, per_seed)
PY
elif [ "$step" = on_policy ]; then  # the tuned A1 game's critic per part of the chart, on the Learner's own states
  .venv/bin/python benchmarks/teacher_on_policy.py --checkpoints="[$T/A1_tg/checkpoints/last/pretrained_model]" \
    --episodes=30 --output_dir=outputs/parts --name=parts_A1_tg --progress=false
else
  P=outputs/parts/games Q=$B/games
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_critic_parts --h1_against=A1 \
    --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10, decision rows; tg = --critic_gradient_parts=translation_gripper (the coupling's cosine and the actor's -Q step in translation and gripper only; margin 1/sqrt(4)); w4 = --teacher_direction_weight=4, against the same games reading the whole chart (pickcube_n10_bad_teacher_commands.sh); frozen transplanted Teachers (200 clean demos, or 50 adversarial); commands in docs/results/pickcube_n10_critic_parts_commands.sh" \
    --runs="{\"A1, tg\": \"$P/A1_tg_s{seed}\", \"A1\": \"$Q/A1_s{seed}\",
      \"A0_dir, 200-demo T, tg\": \"$P/A0_dir_t200_tg_s{seed}\", \"A0_dir, 200-demo T\": \"$Q/A0_dir_t200_s{seed}\",
      \"A0_dir, adversarial T, tg\": \"$P/A0_dir_adv_tg_s{seed}\", \"A0_dir, adversarial T\": \"$Q/A0_dir_adv_s{seed}\",
      \"A0_dir w4, 200-demo T, tg\": \"$P/A0_dir_t200_tg_w4_s{seed}\", \"A0_dir w4, adversarial T, tg\": \"$P/A0_dir_adv_tg_w4_s{seed}\",
      \"A0_dir_beta1, adversarial T, tg\": \"$P/A0_dir_beta1_adv_tg_s{seed}\", \"A0_dir_beta1, adversarial T\": \"$Q/A0_dir_beta1_adv_s{seed}\"}"
fi
