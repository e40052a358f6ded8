#!/bin/bash
# issue 10, 2026-12-19: the bad-Teacher target on PickCube-v1 from 10 demos. A Teacher trained on 50 adversarial demos
# (a decoy goal from a random moment on; 16 of the 50 episodes succeed), transplanted into each training seed's clean
# 10-demo checkpoint and frozen, under the agreement coupling (A0, A0_dir) and under beta = 1 fixed (A0_beta1,
# A0_dir_beta1), against A1 (no Teacher). Two lanes, one per core, from the repository root:
#   bash docs/results/pickcube_n10_bad_teacher_commands.sh prep A & bash ... prep B &
#   bash docs/results/pickcube_n10_bad_teacher_commands.sh games A & bash ... games B &
#   bash docs/results/pickcube_n10_bad_teacher_commands.sh good C & bash ... good D &   (the good-Teacher control)
#   bash docs/results/pickcube_n10_bad_teacher_commands.sh advantage E & bash ... advantage F &   (A6_dir)
#   bash docs/results/pickcube_n10_bad_teacher_commands.sh gather
export OMP_NUM_THREADS=1
step=$1 lane=$2
O=outputs/badteacher
mkdir -p $O outputs/logs outputs/datasets
waitfor() { while [ ! -e "$1" ]; do sleep 15; done; }
D=outputs/datasets
train() {  # out dataset num_demos seed
  [ -f $1/summary.json ] && return
  rm -rf $1
  .venv/bin/magic-train --dataset_root=$2 --num_demos=$3 --output_dir=$1 --steps=3000 --num_threads=1 --seed=$4 \
    --task=PickCube-v1 --eval_episodes=0 --progress=false --policy.absolute_xy=false '--policy.state_columns=[7,8]' \
    > outputs/logs/train_$(basename $1).log 2>&1
}
run() {  # name preset ckpt seed extra...
  local name=$1 preset=$2 ckpt=$3 seed=$4; shift 4
  [ -f $O/games/$name/summary.json ] && return
  rm -rf $O/games/$name
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$ckpt --dataset_root=outputs/datasets/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --env_steps=5000 --eval_freq=2500 --eval_episodes=30 --eval_seed=3000000 --rerun=off --progress=false \
    --preset=$preset --seed=$seed "$@" --output_dir=$O/games/$name > outputs/logs/bt_$name.log 2>&1
}
L() { echo $O/learner_s$1/checkpoints/last/pretrained_model; }
if [ "$step" = prep ]; then
if [ "$lane" = A ]; then
  [ -d $D/pickcube_10/meta ] || .venv/bin/magic-collect --task=PickCube-v1 --num_demos=10 --workers=1 --seed=0 --output=$D/pickcube_10 --repo_id=local/pickcube_10 --progress=false > outputs/logs/collect_clean.log 2>&1
  touch $D/pickcube_10.done
  train outputs/badteacher/learner_s0 $D/pickcube_10 10 0
  train outputs/badteacher/learner_s1 $D/pickcube_10 10 1
  train outputs/badteacher/learner_s2 $D/pickcube_10 10 2
else
  [ -d $D/pickcube_adv50/meta ] || .venv/bin/magic-collect --task=PickCube-v1 --num_demos=50 --workers=1 --seed=0 --variant=adversarial --hold_steps=0 --output=$D/pickcube_adv50 --repo_id=local/pickcube_adv50 --progress=false > outputs/logs/collect_adv.log 2>&1
  touch $D/pickcube_adv50.done
  train outputs/badteacher/teacher_adv_s0 $D/pickcube_adv50 50 0
  train outputs/badteacher/teacher_adv_s1 $D/pickcube_adv50 50 1
  train outputs/badteacher/teacher_adv_s2 $D/pickcube_adv50 50 2
fi
touch outputs/badteacher/prep_$lane.done
elif [ "$step" = games ]; then
T() {  # the adversarial Teacher transplanted into seed $1's clean learner (made once, by whichever lane gets the lock)
  local s=$1
  if mkdir $O/lock_T$s 2>/dev/null; then
    waitfor $O/learner_s$s/summary.json; waitfor $O/teacher_adv_s$s/summary.json
    .venv/bin/python benchmarks/transplant_teacher.py --learner=$(L $s) \
      --teacher=$O/teacher_adv_s$s/checkpoints/last/pretrained_model --output=$O/ckpt_adv_s$s > outputs/logs/transplant_s$s.log 2>&1
    touch $O/ckpt_adv_s$s.done
  fi
  waitfor $O/ckpt_adv_s$s.done
}
A1() { waitfor $O/learner_s$1/summary.json; run A1_s$1 A1 $(L $1) $1; }
ADV() { T $2; run $1_adv_s$2 $1 $O/ckpt_adv_s$2 $2 --teacher_lr=0; }
waitfor $O/prep_$lane.done
if [ "$lane" = A ]; then
  A1 0; ADV A0 0; ADV A0_beta1 0
  ADV A0_dir 1; ADV A0_dir_beta1 1
  A1 2; ADV A0 2; ADV A0_beta1 2
else
  ADV A0_dir 0; ADV A0_dir_beta1 0
  A1 1; ADV A0 1; ADV A0_beta1 1
  ADV A0_dir 2; ADV A0_dir_beta1 2
fi
touch $O/games_$lane.done
elif [ "$step" = good ]; then  # lanes C and D: the same couplings with a good (200-demo clean) Teacher
G() {  # the 200-demo clean Teacher transplanted into seed $1's learner
  local s=$1
  if mkdir $O/lock_G$s 2>/dev/null; then
    train $O/teacher200_s$s $D/pickcube_200 200 $s
    .venv/bin/python benchmarks/transplant_teacher.py --learner=$(L $s) \
      --teacher=$O/teacher200_s$s/checkpoints/last/pretrained_model --output=$O/ckpt_t200_s$s > outputs/logs/transplant_t200_s$s.log 2>&1
    touch $O/ckpt_t200_s$s.done
  fi
  waitfor $O/ckpt_t200_s$s.done
}
GOOD() { G $2; run $1_t200_s$2 $1 $O/ckpt_t200_s$2 $2 --teacher_lr=0; }
if [ "$lane" = C ]; then
  [ -d $D/pickcube_200/meta ] || .venv/bin/magic-collect --task=PickCube-v1 --num_demos=200 --workers=1 --seed=0 --output=$D/pickcube_200 --repo_id=local/pickcube_200 --progress=false > outputs/logs/collect_200.log 2>&1
  touch $D/pickcube_200.done
  waitfor $O/games_B.done
  G 0; G 2
  GOOD A0_dir 0; GOOD A0_dir_beta1 0; GOOD A0_dir 2
else
  waitfor $D/pickcube_200.done; waitfor $O/games_A.done
  G 1
  GOOD A0_dir 1; GOOD A0_dir_beta1 1; GOOD A0_dir_beta1 2
fi
touch $O/good_$lane.done
elif [ "$step" = advantage ]; then  # lanes E and F, after the above: A6's advantage coupling gating the direction
  if [ "$lane" = E ]; then for s in 0 1 2; do run A6_dir_adv_s$s A6_dir $O/ckpt_adv_s$s $s --teacher_lr=0; done
  else for s in 0 1 2; do run A6_dir_t200_s$s A6_dir $O/ckpt_t200_s$s $s --teacher_lr=0; done; fi
else
P=$O/games
.venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_bad_teacher --h1_against=A1 \
  --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10; each training seed's clean 10-demo checkpoint (outputs/datasets/pickcube_10, translation-invariant flags), its Teacher replaced by a Teacher trained with the same flags and seed on 50 adversarial demos (or on 200 clean demos) and frozen (--teacher_lr=0). beta after the 200-update warm-up (mean of coupling/beta_mean over metrics.jsonl rows with update >= 200), seeds 0 / 1 / 2 - A0 adversarial 0.029 / 0.036 / 0.025; A0_dir adversarial 0.034 / 0.038 / 0.029; A0_dir 200-demo clean 0.060 / 0.044 / 0.140; A6_dir adversarial 0.496 / 0.497 / 0.498; A6_dir 200-demo clean 0.499 / 0.497 / 0.497; beta1 presets 0.976-0.977 (the first logged row after the warm-up still averages warm-up updates); commands in docs/results/pickcube_n10_bad_teacher_commands.sh." --runs="{
  \"A0, adversarial Teacher\": \"$P/A0_adv_s{seed}\", \"A1\": \"$P/A1_s{seed}\",
  \"A0_beta1, adversarial Teacher\": \"$P/A0_beta1_adv_s{seed}\", \"A0_dir, adversarial Teacher\": \"$P/A0_dir_adv_s{seed}\",
  \"A0_dir_beta1, adversarial Teacher\": \"$P/A0_dir_beta1_adv_s{seed}\",
  \"A0_dir, 200-demo clean Teacher\": \"$P/A0_dir_t200_s{seed}\", \"A0_dir_beta1, 200-demo clean Teacher\": \"$P/A0_dir_beta1_t200_s{seed}\",
  \"A6_dir, adversarial Teacher\": \"$P/A6_dir_adv_s{seed}\", \"A6_dir, 200-demo clean Teacher\": \"$P/A6_dir_t200_s{seed}\"}"
fi
