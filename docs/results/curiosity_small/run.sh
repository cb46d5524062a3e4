#!/usr/bin/env bash
# The curiosity checks on the `small` setting of the transfer experiment (its domain-A data,
# pretraining and planner budget), with the planner that plans only what the robot does.
# Writes everything under $OUT (default outputs/curiosity_small) and the summary metrics.json
# next to this script, and the docs/results.md block from it. Rerunning skips finished steps. ~90 min on
# 2 CPU cores.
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


# 5. D's regularisation, chosen on domain A only: 200 more pretraining steps per variant, then D's
#    AUC on held-out domain-A episodes and the oracle check in domain A (seeds 950000+). Rule, fixed
#    before the runs: the variant with the highest mean oracle rho becomes the default if its rho
#    exceeds the unregularised variant's by more than 2 SE of the paired difference; otherwise none.
[ -f $OUT/a_val/meta/info.json ] || $BIN/advcurio-collect --domain=A --policy=random --episodes=20 --seed=950000 \
  --repo_id=local/advcurio_a_val --root=$OUT/a_val --progress=false
for variant in none:0:0 smooth:0.1:0 noise:0:0.05 both:0.1:0.05; do
  IFS=: read name smooth noise <<< "$variant"
  V=$OUT/dreg_$name; VK=$V/checkpoints/last/pretrained_model
  [ -f $VK/model.safetensors ] || $BIN/lerobot-train --policy.path=$CK --policy.device=cpu --policy.push_to_hub=false \
    --policy.d_label_smoothing=$smooth --policy.d_instance_noise=$noise \
    --dataset.repo_id=local/advcurio_a_random --dataset.root=$OUT/a_random --dataset.video_backend=pyav \
    --steps=200 --batch_size=8 --save_freq=200 --log_freq=50 --num_workers=0 --wandb.enable=false --seed=2000 \
    --output_dir=$V
  [ -f $V/eval_a_val.json ] || $BIN/advcurio-evaluate --policy_path=$VK --dataset.repo_id=local/advcurio_a_val \
    --dataset.root=$OUT/a_val --output=$V/eval_a_val.json --progress=false
  [ -f $V/oracle_a_val.json ] || $BIN/advcurio-evaluate --mode=oracle --domain=A --seed=950000 --policy_path=$VK \
    --replans=24 --candidates=16 $CEM --output=$V/oracle_a_val.json --progress=false
done

# the choice of step 5, by its rule (written to $OUT/dreg_choice.json)
[ -f $OUT/dreg_choice.json ] || $BIN/python - "$OUT" <<'PY'
import json, math, sys
from pathlib import Path
out = Path(sys.argv[1])
rows = {}
for name in ("none", "smooth", "noise", "both"):
    o = json.loads((out / f"dreg_{name}" / "oracle_a_val.json").read_text())
    e = json.loads((out / f"dreg_{name}" / "eval_a_val.json").read_text())
    rows[name] = {"rho": o["rho"], "d_auc": e["d_auc"], "l2": e["l2"], "tie_rate": o["tie_rate"]["mean"],
                  "per_replan": [r["rho"] for r in o["records"]]}
base = rows["none"]["per_replan"]
choice, reason = "none", "no variant beat the unregularised D by more than 2 SE"
best = max(rows, key=lambda k: rows[k]["rho"]["mean"])
if best != "none":
    d = [a - b for a, b in zip(rows[best]["per_replan"], base) if math.isfinite(a) and math.isfinite(b)]
    mean = sum(d) / len(d); se = (sum((x - mean) ** 2 for x in d) / (len(d) - 1) / len(d)) ** 0.5
    rows[best]["paired_gain_vs_none"] = {"mean": mean, "se": se}
    if mean > 2 * se:
        choice, reason = best, f"rho gain {mean:.3f} > 2 SE ({se:.3f}) over the unregularised D"
(out / "dreg_choice.json").write_text(json.dumps({"choice": choice, "reason": reason, "variants": rows}, indent=2))
print("D regularisation:", choice, "-", reason)
PY
SEL=$($BIN/python -c "import json,sys; print(json.load(open('$OUT/dreg_choice.json'))['choice'])")
CKSEL=$OUT/dreg_$SEL/checkpoints/last/pretrained_model

# 6. online refit: curious collection in domain B refitting M and D every 2 episodes (50 steps of
#    batch 8), from the chosen model; then the oracle check, on the same held-out contexts, for the
#    model before and after the refits (a paired comparison)
[ -f $OUT/oracle_b_start.json ] || $BIN/advcurio-evaluate --mode=oracle --policy_path=$CKSEL --replans=32 \
  --candidates=16 $CEM --output=$OUT/oracle_b_start.json --progress=false
[ -f $OUT/b_curious_online/meta/info.json ] || $BIN/advcurio-collect --domain=B --policy=curious \
  --policy_path=$CKSEL --episodes=8 --seed=6000 $CEM --online_update_every=2 --online_update_steps=50 \
  --repo_id=local/b_curious_online --root=$OUT/b_curious_online --progress=false
[ -f $OUT/oracle_b_refit.json ] || $BIN/advcurio-evaluate --mode=oracle \
  --policy_path=$OUT/b_curious_online.refits/refit_000008 --replans=32 --candidates=16 $CEM \
  --output=$OUT/oracle_b_refit.json --progress=false
[ -f $OUT/eval_b_control_start.json ] || $BIN/advcurio-evaluate --policy_path=$CKSEL \
  --dataset.repo_id=local/advcurio_b_control --dataset.root=$OUT/b_control --output=$OUT/eval_b_control_start.json \
  --progress=false
[ -f $OUT/eval_b_control_refit.json ] || $BIN/advcurio-evaluate \
  --policy_path=$OUT/b_curious_online.refits/refit_000008 --dataset.repo_id=local/advcurio_b_control \
  --dataset.root=$OUT/b_control --output=$OUT/eval_b_control_refit.json --progress=false

M=docs/results/curiosity_small/metrics.json
$BIN/python tools/write_results.py curiosity-summary $OUT $M
$BIN/python tools/write_results.py curiosity-checks docs/results.md $M
echo "wrote $M and the docs/results.md block"
