#!/usr/bin/env bash
# The curiosity checks on the `small` setting of the transfer experiment (its domain-A data,
# pretraining and planner budget), with the planner that plans only what the robot does.
# Writes everything under $OUT (default outputs/curiosity_small) and the summary metrics.json
# next to this script. Rerunning skips finished steps. ~40 min on 2 CPU cores.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../../.."
OUT=${OUT:-outputs/curiosity_small}
BIN=.venv/bin
export HF_HUB_OFFLINE=1 MUJOCO_GL=${MUJOCO_GL:-egl}
CK=$OUT/pretrain/checkpoints/last/pretrained_model
CEM="--cem_samples=64 --cem_iterations=2"

# 1. domain A: 200 random episodes (the experiment's collect_a), then joint pretraining of M and D
[ -f $OUT/a_random/meta/info.json ] || $BIN/advcurio-collect --domain=A --policy=random --episodes=200 --seed=0 \
  --repo_id=local/advcurio_a_random --root=$OUT/a_random --progress=false
[ -f $CK/model.safetensors ] || $BIN/lerobot-train --policy.type=advcurio --policy.preset=small \
  --policy.device=cpu --policy.push_to_hub=false --policy.scheduled_sampling_k=150 \
  --policy.cem_samples=64 --policy.cem_iterations=2 --policy.cem_elites=8 --policy.replan_interval=4 \
  --dataset.repo_id=local/advcurio_a_random --dataset.root=$OUT/a_random --dataset.video_backend=pyav \
  --steps=1000 --batch_size=8 --save_freq=250 --log_freq=100 --num_workers=0 --wandb.enable=false --seed=1000 \
  --output_dir=$OUT/pretrain

# 2. D's health on held-out domain-B clips (the experiment's control seeds)
[ -f $OUT/b_control/meta/info.json ] || $BIN/advcurio-collect --domain=B --policy=random --episodes=20 \
  --seed=900000 --repo_id=local/advcurio_b_control --root=$OUT/b_control --progress=false
[ -f $OUT/eval_b_control.json ] || $BIN/advcurio-evaluate --policy_path=$CK --dataset.repo_id=local/advcurio_b_control \
  --dataset.root=$OUT/b_control --output=$OUT/eval_b_control.json --progress=false

# 3. the oracle check: D's realism vs M's true error on the candidates it ranks (seeds 800000+)
[ -f $OUT/oracle.json ] || $BIN/advcurio-evaluate --mode=oracle --policy_path=$CK --replans=32 --candidates=16 \
  $CEM --output=$OUT/oracle.json --progress=false

# 4. curious vs random collection from the same episode seeds: motion lost to the walls
[ -f $OUT/b_curious/meta/info.json ] || $BIN/advcurio-collect --domain=B --policy=curious --policy_path=$CK \
  --episodes=4 --seed=5000 $CEM --repo_id=local/b_curious --root=$OUT/b_curious --progress=false
[ -f $OUT/b_random/meta/info.json ] || $BIN/advcurio-collect --domain=B --policy=random --episodes=4 --seed=5000 \
  --repo_id=local/b_random --root=$OUT/b_random --progress=false

$BIN/python - "$OUT" docs/results/curiosity_small/metrics.json <<'PY'
import json, platform, subprocess, sys
from pathlib import Path

from lerobot_advcurio.evaluation.exploration import dataset_columns, wall_stats

out, dest = Path(sys.argv[1]), Path(sys.argv[2])
ev = json.loads((out / "eval_b_control.json").read_text())
oracle = json.loads((out / "oracle.json").read_text())
walls = {}
for arm in ("curious", "random"):
    cols = dataset_columns(f"local/b_{arm}", out / f"b_{arm}")
    walls[arm] = wall_stats(cols["state"], cols["action"], cols["applied_action"])
cpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
model = next((l.split(":", 1)[1].strip() for l in cpu.splitlines() if l.startswith("Model name")), platform.processor())
summary = {
    "setting": "small: 200 random domain-A episodes, 1000 pretraining steps (batch 8), CEM 64 x 2",
    "machine": {"cpu": model, "threads": __import__("os").cpu_count()},
    "d_health_b_control": {k: ev[k] for k in ("d_auc", "d_real_logit", "d_fake_logit", "windows", "l2",
                                              "copy_last_frame_l2")},
    "oracle": {k: v for k, v in oracle.items() if k != "records"},
    "oracle_per_replan": [{k: r[k] for k in ("seed", "rho", "plan_l2", "random_l2", "tie_rate", "sigmoid_tie_rate")}
                          for r in oracle["records"]],
    "walls": walls,
}
dest.write_text(json.dumps(summary, indent=2))
print(json.dumps({k: summary[k] for k in ("d_health_b_control", "walls")}, indent=1))
print("rho", oracle["rho"], "tie", oracle["tie_rate"]["mean"], "sigmoid tie", oracle["sigmoid_tie_rate"]["mean"])
PY
