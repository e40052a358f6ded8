#!/bin/bash
# issue 10, 2026-12-24 (third session): mirrored demos (`--policy.mirror_augmentation=true`, lerobot_magic/augmentation.py).
# The positions Learners fail where the cube's yaw relative to the hand is +20..+45 deg (success 0.3-0.7 over nine
# checkpoints) and succeed at -45..-20 (mostly 1.0): the ten demos' relative yaws are -33..+20 deg. A mirror flips that
# sign. Recipe: the positions recipe of pickcube_yaw_aug_commands.sh (the clean 10 demos, 3000 offline steps, one thread,
# absolute_xy=false, the gripper's state columns) plus the mirror. From the repository root, one or two lanes
# (copy this file and the lib first if you will edit the tree while it runs):
#   bash docs/results/pickcube_mirror_commands.sh probe [& bash docs/results/pickcube_mirror_commands.sh probe &]
# Tuning probe: training seeds 0 and 1, tuning seeds 1 000 000..., 50 episodes (positions alone, seed 0: 78 %).
# Report: training seeds 0-2 on the report seeds (3 000 000..., 50 episodes), then the game from each (A0 and A1 at the
# game's defaults, D_E mirrored and turned as offline, 30 report episodes every 5000 env steps, ${GAME_STEPS:-20000}
# env steps), then training seeds 3-5 held out on evaluation seeds 5 000 000...; `extend` resumes each game to 50 000:
#   bash docs/results/pickcube_mirror_commands.sh report [& ... report &], then ... gather_offline, ... gather_game
#   bash docs/results/pickcube_mirror_commands.sh extend [& ... extend &], then ... gather_game
# Another ten demos (collection seeds 7000..., which no run above saw; outputs/datasets/pickcube_10x), positions alone
# and with the mirror, training seed 0, evaluation seeds 5 000 000..., 50 episodes (`external`, before `extend` in
# the session's queue):
#   bash docs/results/pickcube_mirror_commands.sh external [& ... external &], then ... gather_offline
# In the same lanes after it: StackCube-v1 from its first 10 demos with the mirror (pickcube_yaw_aug_commands.sh's
# stack_probe recipe: positions alone 88 % / success_at_end 52 on the tuning seeds):
#   bash docs/results/pickcube_mirror_commands.sh external  (runs c10x x_positions_s0 x_mirror_s0 stack10_mirror_s0)
# The games' 30 report episodes start at 100 %, so the offline Learners and the games at 20k are evaluated again on 100
# fresh scenes (evaluation seeds 7 000 000..., which nothing above saw) with benchmarks/failure_modes.py (success and,
# per episode, the grasp and the scene), then gathered:
#   bash docs/results/pickcube_mirror_commands.sh fine [& ... fine &], then ... gather_fine
# Fewer demos (probe: the first 5 of pickcube_10, training seeds 0 and 1, tuning seeds 1 000 000..., 50 episodes), positions
# alone and with the mirror, then the game from the mirror Learner (A0 and A1, 10 000 env steps, 30 tuning episodes every
# 5000), where the offline policy may leave the game room to help:
#   bash docs/results/pickcube_mirror_commands.sh few [& ... few &], then ... gather_few
# The same on the report seeds, for H1 where the game has room: the 5-demo mirror Learners of training seeds 0-2 on the
# report seeds (3 000 000..., 50 episodes), the game from each (A0 and A1, D_E those 5 demos, 20 000 env steps, 30
# report episodes every 5000), then the 5-demo positions Learners beside them:
#   bash docs/results/pickcube_mirror_commands.sh few_report [& ... few_report &], then ... gather_few_game
# and those on 100 fresh scenes as `fine` (evaluation seeds 7 000 000...):
#   bash docs/results/pickcube_mirror_commands.sh few_fine [& ... few_fine &], then FINE=fine5 ... gather_fine
# On the 30 report scenes A0 lifts to 87 % at 5k on all three seeds and falls back as beta_t drops to 0.00-0.03 on two
# of them (on the 100 fresh scenes it is level with A1 at 5k): the same games with beta = 1 everywhere (A0_beta1,
# 10 000 env steps, then its 10k checkpoints on the fresh scenes) ask whether the Teacher kept trusted lifts:
#   bash docs/results/pickcube_mirror_commands.sh few_beta1 [& ... few_beta1 &], then ... gather_few_game
source docs/results/pickcube_n10_lib.sh  # waitfor, run_queue, OMP_NUM_THREADS=1, D
C=outputs/mirror/claims G=outputs/mirror/games
mkdir -p $C $G
learner() { echo outputs/mirror/$1_s$2; }  # name seed
train_mirror() {  # name seed eval_seed mirror(true|false) [dataset num_demos task, default pickcube_10 10 PickCube-v1]
  local out=$(learner $1 $2)
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-train --dataset_root=$D/${5:-pickcube_10} --num_demos=${6:-10} --output_dir=$out --steps=3000 \
    --num_threads=1 --seed=$2 --task=${7:-PickCube-v1} --eval_episodes=50 --eval_seed=$3 --progress=false --policy.absolute_xy=false \
    '--policy.state_columns=[7,8]' --policy.yaw_augmentation=positions --policy.mirror_augmentation=$4 \
    > outputs/logs/mirror_$1_s$2.log 2>&1
}
play() {  # preset seed [learner num_demos]: the game from the seed's Learner (default mirror, 10 demos) into
  # $G/<preset>_s<seed>, or $G/<learner>_<preset>_s<seed> for another Learner
  local from=${3:-mirror} out=$G/$([ -n "$3" ] && echo $3_)$1_s$2
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --policy.path=$(learner $from $2)/checkpoints/last/pretrained_model --dataset_root=$D/pickcube_10 \
    --dataset_repo_id=local/pickcube_10 --num_demos=${4:-10} --eval_episodes=30 --rerun=off --progress=false \
    --env_steps=${GAME_STEPS:-20000} --eval_freq=5000 --eval_seed=3000000 --preset=$1 --seed=$2 --output_dir=$out \
    > outputs/logs/mirror_game_$([ -n "$3" ] && echo $3_)$1_s$2.log 2>&1
}
extend() {  # preset seed env_steps: the game resumed (its checkpoint holds buffers, players and RNG) to env_steps
  local out=$G/$1_s$2
  [ "$(.venv/bin/python -c "import json; print(json.load(open('$out/summary.json'))['env_steps'] >= $3)")" = True ] && return
  .venv/bin/magic-finetune --resume=true --policy.path=$(learner mirror $2)/checkpoints/last/pretrained_model \
    --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 --num_demos=10 --eval_episodes=30 --rerun=off \
    --progress=false --env_steps=$3 --eval_freq=5000 --eval_seed=3000000 --preset=$1 --seed=$2 --output_dir=$out \
    > outputs/logs/mirror_game_$1_s$2_$3.log 2>&1
}
fine() {  # name out_dir learner game_prefix: 100 fresh scenes (7e6) for the Learner's seeds 0-2 (name *_offline) or
  # for their games ($G/<game_prefix><preset>_s<seed>) at 20 000 env steps (name *_A0, *_A1) or at their first
  # checkpoint after 5000 (name *_A0_5k, *_A1_5k); A0_beta1's at 10 000 (name *_beta1)
  [ -f $2/$1.json ] || .venv/bin/python benchmarks/failure_modes.py --episodes=100 --seed=7000000 --output_dir=$2 \
    --name=$1 --checkpoints="[$(for s in 0 1 2; do
      case $1 in *_offline) printf '%s,' $(learner $3 $s)/checkpoints/last/pretrained_model ;;
                 *_beta1) printf '%s,' $G/$4A0_beta1_s$s/checkpoints/000010000/pretrained_model ;;
                 *_5k) p=${1%_5k}; printf '%s,' $(ls -d $G/$4${p##*_}_s$s/checkpoints/0000050* | head -1)/pretrained_model ;;
                 *) printf '%s,' $G/$4${1##*_}_s$s/checkpoints/000020000/pretrained_model ;; esac; done | sed 's/,$//')]" \
    > outputs/logs/mirror_$1.log 2>&1
}
job() {
  local s=${1##*_s} m=${1%_s*}
  case $1 in
    c10) build_job c10 ;;
    tune_mirror_s*) train_mirror $m $s 1000000 true ;;
    tune_positions_s*) train_mirror $m $s 1000000 false ;;
    mirror_s*) train_mirror mirror $s $([ $s -ge 3 ] && echo 5000000 || echo 3000000) true ;;
    c10x) collect pickcube_10x 10 --seed=7000 ;;  # the lib's collect; the later --seed wins
    x_positions_s*|x_mirror_s*) train_mirror $m $s 5000000 $([ $m = x_mirror ] && echo true || echo false) pickcube_10x ;;
    stack10_mirror_s0) train_mirror $m $s 1000000 true stack_100 10 StackCube-v1 ;;
    fine_offline|fine_A0|fine_A1) fine $1 outputs/mirror/fine mirror "" ;;
    fine5_offline|fine5_A0|fine5_A1|fine5_A0_5k|fine5_A1_5k|fine5_beta1) fine $1 outputs/mirror/fine5 n5r_mirror n5r_mirror_ ;;
    n5_positions_s*|n5_mirror_s*) train_mirror $m $s 1000000 $([ $m = n5_mirror ] && echo true || echo false) pickcube_10 5 ;;
    G5_A0_s0|G5_A1_s0) [ -f $G/n5_${m#G5_}_s0/summary.json ] || .venv/bin/magic-finetune \
      --policy.path=outputs/mirror/n5_mirror_s0/checkpoints/last/pretrained_model --dataset_root=$D/pickcube_10 \
      --dataset_repo_id=local/pickcube_10 --num_demos=5 --eval_episodes=30 --rerun=off --progress=false --env_steps=10000 \
      --eval_freq=5000 --eval_seed=1000000 --preset=${m#G5_} --seed=0 --output_dir=$G/n5_${m#G5_}_s0 \
      > outputs/logs/mirror_game_n5_${m#G5_}_s0.log 2>&1 ;;
    G_A0_s*|G_A1_s*) play ${m#G_} $s ;;
    n5r_mirror_s*|n5r_positions_s*) train_mirror $m $s 3000000 $([ $m = n5r_mirror ] && echo true || echo false) pickcube_10 5 ;;
    G5r_A0_s*|G5r_A1_s*) play ${m#G5r_} $s n5r_mirror 5 ;;
    G5b_s*) GAME_STEPS=10000 play A0_beta1 $s n5r_mirror 5 ;;
    X*_A0_s*|X*_A1_s*) m=${m#X}; extend ${m#*_} $s ${m%%_*} ;;
    *) echo "no job named $1" >&2; return 2 ;;
  esac
}
deps() { case $1 in c10|c10x|stack10_*|n5_*) ;; G5_*) echo n5_mirror_s0 ;; G5r_*|G5b_*) echo n5r_mirror_s${1##*_s} ;; fine_offline) echo mirror_s0 mirror_s1 mirror_s2 ;; fine_A*) echo G_${1#fine_}_s0 G_${1#fine_}_s1 G_${1#fine_}_s2 ;; fine5_offline) echo n5r_mirror_s0 n5r_mirror_s1 n5r_mirror_s2 ;; fine5_beta1) echo G5b_s0 G5b_s1 G5b_s2 ;; fine5_A*_5k) m=${1#fine5_}; m=${m%_5k}; echo G5r_${m}_s0 G5r_${m}_s1 G5r_${m}_s2 ;; fine5_A*) echo G5r_${1#fine5_}_s0 G5r_${1#fine5_}_s1 G5r_${1#fine5_}_s2 ;; x_*) echo c10x ;; G_*) echo mirror_s${1##*_s} ;; X*) m=${1#X}; echo G_${m#*_} ;; *) echo c10 ;; esac; }
case $1 in
  probe) run_queue c10 tune_mirror_s0 tune_mirror_s1 tune_positions_s1 ;;
  report) run_queue c10 mirror_s0 mirror_s1 mirror_s2 G_A0_s0 G_A1_s0 G_A0_s1 G_A1_s1 G_A0_s2 G_A1_s2 \
    mirror_s3 mirror_s4 mirror_s5 ;;
  external) run_queue c10x x_positions_s0 x_mirror_s0 stack10_mirror_s0 ;;
  fine) run_queue fine_offline fine_A0 fine_A1 ;;
  few_fine) run_queue fine5_A0_5k fine5_A1_5k fine5_offline fine5_A0 fine5_A1 ;;
  few_beta1) run_queue G5b_s0 G5b_s1 G5b_s2 fine5_beta1 ;;
  few) run_queue n5_positions_s0 n5_mirror_s0 G5_A0_s0 G5_A1_s0 n5_positions_s1 n5_mirror_s1 ;;
  few_report) run_queue n5r_mirror_s0 n5r_mirror_s1 n5r_mirror_s2 G5r_A0_s0 G5r_A1_s0 G5r_A0_s1 G5r_A1_s1 G5r_A0_s2 \
    G5r_A1_s2 n5r_positions_s0 n5r_positions_s1 n5r_positions_s2 ;;
  gather_few_game) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_mirror_n5_game \
    --h1_against=A1 --note="PickCube-v1, the first 5 of the 10 clean demos, the positions recipe with mirror_augmentation=true (3000 offline steps, training seeds 0-2); the game's defaults with those 5 demos as D_E, mirrored and turned as offline; report seeds 3 000 000..., 30 episodes every 5000 env steps; A0_beta1 (few_beta1) ran 10 000 env steps, so its bar in the plot is at 10k, not 20k; commands in docs/results/pickcube_mirror_commands.sh (few_report, few_beta1)." \
    --runs="{\"A0\": \"$G/n5r_mirror_A0_s{seed}\", \"A1\": \"$G/n5r_mirror_A1_s{seed}\", \"A0_beta1\": \"$G/n5r_mirror_A0_beta1_s{seed}\"}" ;;
  gather_few) .venv/bin/python - <<'PY'
import json, os
offline = {m: {f"seed {s}": {k: json.load(open(f"outputs/mirror/n5_{m}_s{s}/summary.json"))[k] for k in ("success_once", "success_at_end")}
               for s in (0, 1) if os.path.exists(f"outputs/mirror/n5_{m}_s{s}/summary.json")} for m in ("positions", "mirror")}
games = {}
for p in ("A0", "A1"):
    d = json.load(open(f"outputs/mirror/games/n5_{p}_s0/summary.json"))
    games[p] = {"curve": [[e["env_step"], e["success_once"], e["success_at_end"]] for e in d["evals"]],
                "env_steps_per_s": d["env_steps_per_s"], "learner_updates": d["learner_updates"], "beta": d.get("beta")}
report = {m: {f"seed {s}": {k: json.load(open(f"outputs/mirror/n5r_{m}_s{s}/summary.json"))[k] for k in ("success_once", "success_at_end")}
              for s in (0, 1, 2) if os.path.exists(f"outputs/mirror/n5r_{m}_s{s}/summary.json")} for m in ("positions", "mirror")}
for m, runs in report.items():
    seeds = list(runs.values())
    for k in ("success_once", "success_at_end"):
        v = [r[k] for r in seeds]
        runs[f"{k} mean +- std"] = [round(sum(v) / len(v), 4), round((sum((x - sum(v) / len(v)) ** 2 for x in v) / len(v)) ** 0.5, 4)] if v else None
out = {"task": "PickCube-v1", "dataset": "the first 5 demos of outputs/datasets/pickcube_10", "game_training_seed": 0,
       "offline": {"eval_seed": 1000000, "eval_episodes": 50, "steps": 3000, "recipes": offline},
       "offline report (few_report: training seeds 0-2, report seeds 3e6, 50 episodes)": report,
       "game": {"from": "the n5 mirror Learner", "env_steps": 10000, "eval_seed": 1000000, "eval_episodes": 30,
                "curve_columns": ["env_step", "success_once", "success_at_end"], "presets": games},
       "command": "bash docs/results/pickcube_mirror_commands.sh few (two lanes), ... few_report, then ... gather_few"}
json.dump(out, open("docs/results/pickcube_mirror_few.json", "w"), indent=2)
print(json.dumps(out)[:800])
PY
  ;;
  gather_fine) .venv/bin/python - <<'PY'
import json, os
import matplotlib
import numpy as np
matplotlib.use("Agg")
import matplotlib.pyplot as plt
fine = os.environ.get("FINE", "fine")  # fine: the 10-demo Learners and games; fine5: the 5-demo ones (few_report)
demos = 5 if fine == "fine5" else 10
groups = {"offline": f"{fine}_offline", "A0 at 5k": f"{fine}_A0_5k", "A1 at 5k": f"{fine}_A1_5k",
          "A0 at 20k": f"{fine}_A0", "A1 at 20k": f"{fine}_A1", "A0_beta1 at 10k": f"{fine}_beta1"}
groups = {label: name for label, name in groups.items() if os.path.exists(f"outputs/mirror/{fine}/{name}.json")}
step = "few_fine and few_beta1" if fine == "fine5" else "fine"
out = {"task": "PickCube-v1", "demos": demos, "episodes": 100, "eval_seed": 7000000, "seeds": [0, 1, 2],
       "command": f"bash docs/results/pickcube_mirror_commands.sh {step} (two lanes), then FINE={fine} ... gather_fine",
       "groups": {}}
for label, name in groups.items():
    d = json.load(open(f"outputs/mirror/{fine}/{name}.json"))
    per = []
    for ck, run in d["checkpoints"].items():
        eps = run["episodes"]
        fails = [e for e in eps if not e["success"]]
        per.append({"checkpoint": ck, "success_once": float(np.mean([e["success"] for e in eps])),
                    "failures": len(fails), "failures_after_grasping": sum(e["grasped"] for e in fails),
                    "failed_seeds": [e["seed"] for e in fails]})
    sr = [p["success_once"] for p in per]
    out["groups"][label] = {"success_once_mean": float(np.mean(sr)), "success_once_std": float(np.std(sr)), "per_seed": per}
json.dump(out, open(f"docs/results/pickcube_mirror_{fine}_eval.json", "w"), indent=2)
labels = list(out["groups"])
fig, ax = plt.subplots(figsize=(1.5 * len(labels) + 0.5, 3.2))
ax.bar(range(len(labels)), [out["groups"][l]["success_once_mean"] * 100 for l in labels],
       yerr=[out["groups"][l]["success_once_std"] * 100 for l in labels], capsize=4,
       color=["grey" if l == "offline" else "C2" if "beta1" in l else "C0" if l.startswith("A0") else "C1" for l in labels])
for i, l in enumerate(labels):
    ax.scatter([i] * 3, [p["success_once"] * 100 for p in out["groups"][l]["per_seed"]], color="k", s=10, zorder=3)
ax.axhline(95, color="r", lw=0.8, ls="--"); ax.set_xticks(range(len(labels)), labels, fontsize=8); ax.set_ylim(60 if demos == 5 else 80, 100.5)
ax.set_ylabel("success_once (%)"); ax.grid(alpha=0.3, axis="y")
ax.set_title(f"PickCube-v1 from {demos} demos (positions + mirror)\n3 seeds x 100 fresh scenes from 7e6", fontsize=8)
fig.tight_layout(); fig.savefig(f"docs/results/pickcube_mirror_{fine}_eval.png", dpi=120)
for l in labels:
    g = out["groups"][l]
    print(l, round(g["success_once_mean"] * 100, 1), round(g["success_once_std"] * 100, 1), [p["success_once"] for p in g["per_seed"]],
          "failures after grasping", [f'{p["failures_after_grasping"]}/{p["failures"]}' for p in g["per_seed"]])
PY
  ;;
  extend) run_queue X50000_A0_s0 X50000_A1_s0 X50000_A0_s1 X50000_A1_s1 X50000_A0_s2 X50000_A1_s2 ;;
  gather_game) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_mirror_game --h1_against=A1 \
    --note="PickCube-v1, 10 clean demos, the positions recipe with mirror_augmentation=true (3000 offline steps); the game's defaults, D_E mirrored and turned as offline; report seeds 3 000 000..., 30 episodes every 5000 env steps; commands in docs/results/pickcube_mirror_commands.sh (report, extend)." \
    --runs="{\"A0\": \"$G/A0_s{seed}\", \"A1\": \"$G/A1_s{seed}\"}" ;;
  gather_offline) .venv/bin/python - <<'PY'
import json, os
import matplotlib
import numpy as np
matplotlib.use("Agg")
import matplotlib.pyplot as plt
groups = {"report (training seeds 0-2, evaluation seeds 3e6)": ([0, 1, 2], ""),
          "held out (training seeds 3-5, evaluation seeds 5e6)": ([3, 4, 5], ""),
          "another 10 demos (pickcube_10x, training seed 0, evaluation seeds 5e6)": ([0], "x")}
out = {"task": "PickCube-v1", "dataset": "outputs/datasets/pickcube_10 (10 clean demos, collection seed 0)",
       "steps": 3000, "eval_episodes": 50,
       "recipe": "--policy.absolute_xy=false --policy.state_columns=[7,8] --policy.yaw_augmentation=positions "
                 "[--policy.mirror_augmentation=true]; positions runs from pickcube_yaw_aug_commands.sh (offline, heldout)",
       "tuning (training seeds 0 / 1, evaluation seeds 1e6)": {"positions": [0.78, 0.78], "positions + mirror": [
           json.load(open(f"outputs/mirror/tune_mirror_s{s}/summary.json"))["success_once"] for s in (0, 1)]},
       "command": "bash docs/results/pickcube_mirror_commands.sh report (two lanes), ... external, then ... gather_offline",
       "groups": {}}
for g, (seeds, x) in groups.items():
    recipes = ({"positions": "outputs/mirror/x_positions_s{}", "positions + mirror": "outputs/mirror/x_mirror_s{}"} if x
               else {"positions": "outputs/yaw_aug/positions_s{}", "positions + mirror": "outputs/mirror/mirror_s{}"})
    if not all(os.path.exists(p.format(s) + "/summary.json") for p in recipes.values() for s in seeds):
        continue
    out["groups"][g] = {}
    for name, pattern in recipes.items():
        runs = [json.load(open(pattern.format(s) + "/summary.json")) for s in seeds]
        out["groups"][g][name] = {k: {"mean": float(np.mean([r[k] for r in runs])), "std": float(np.std([r[k] for r in runs])),
                                      "per_seed": [r[k] for r in runs]} for k in ("success_once", "success_at_end")}
        out["groups"][g][name]["train_s"] = [r["train_s"] for r in runs]
        out["groups"][g][name]["eval_seed"] = runs[0]["eval_seed"]
json.dump(out, open("docs/results/pickcube_mirror_offline.json", "w"), indent=2)
fig, axes = plt.subplots(1, len(out["groups"]), figsize=(4.2 * len(out["groups"]), 3.3), squeeze=False)
for ax, (g, rows) in zip(axes[0], out["groups"].items()):
    x = np.arange(len(rows))
    for i, k in enumerate(("success_once", "success_at_end")):
        ax.bar(x + (i - 0.5) * 0.38, [r[k]["mean"] * 100 for r in rows.values()], 0.38,
               yerr=[r[k]["std"] * 100 for r in rows.values()], capsize=4, label=k)
        for j, r in enumerate(rows.values()):
            ax.scatter([x[j] + (i - 0.5) * 0.38] * len(r[k]["per_seed"]), [v * 100 for v in r[k]["per_seed"]], color="k", s=8, zorder=3)
    ax.axhline(95, color="r", lw=0.8, ls="--")
    ax.set_xticks(x, list(rows), fontsize=8); ax.set_ylim(0, 100); ax.set_ylabel("success (%)")
    ax.set_title(g, fontsize=7); ax.grid(alpha=0.3, axis="y"); ax.legend(fontsize=7, loc="lower right")
fig.suptitle("PickCube-v1 offline from 10 demos, 3000 steps, 50 unseen episodes per seed", fontsize=8)
fig.tight_layout(); fig.savefig("docs/results/pickcube_mirror_offline.png", dpi=120)
for g, rows in out["groups"].items():
    print(g, {n: {k: (round(v["mean"] * 100, 1), round(v["std"] * 100, 1), v["per_seed"]) for k, v in r.items() if k.startswith("success")} for n, r in rows.items()})
PY
  ;;
  *) echo "usage: $0 probe|report|external|fine|few|few_report|few_fine|few_beta1|extend|gather_offline|gather_game|gather_fine|gather_few|gather_few_game" >&2; exit 2 ;;
esac
