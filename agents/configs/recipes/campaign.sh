#!/usr/bin/env bash
# Training campaigns of training recipe v1 (README "Training recipe v1"): the exact commands behind
# the README's learned-agent tables and the shipped v1 policies. Run from the repository root:
#
#   bash agents/configs/recipes/campaign.sh nominal      # PPO, SAC, residual PPO, residual SAC on `paper`, seeds 0-2
#   bash agents/configs/recipes/campaign.sh current      # residual PPO on paper_current, seeds 0-2
#   bash agents/configs/recipes/campaign.sh conditions   # residual PPO on current + noisy + lag, seeds 0-2
#   bash agents/configs/recipes/campaign.sh link         # residual PPO on paper_harsh + paper_lossy, seeds 0-2
#   bash agents/configs/recipes/campaign.sh integral     # residual PPO + residual.integral, paper_auv under a current and paper_current
#   bash agents/configs/recipes/campaign.sh auv          # residual PPO, integral + taper, paper_auv under a current, seeds 0-2
#
# JOBS (default 2) trainings run at a time; SEEDS (default "0 1 2") picks the seeds; OUT
# (default runs) is the parent folder of the run folders (existing run folders are refused,
# as by `coordpf train`). The evaluation commands follow in the README.
set -euo pipefail

JOBS=${JOBS:-2}
SEEDS=${SEEDS:-0 1 2}
OUT=${OUT:-runs}
R=agents/configs/recipes
COMMON=(--set progress_bar=false --set tensorboard=false --set checkpoint_freq=0)
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}

run() {  # run ARGS...: one training, at most JOBS at a time, its log beside its run folder
    while (( $(jobs -rp | wc -l) >= JOBS )); do wait -n; done
    local out=${*: -1}
    echo "+ coordpf train $*" >&2
    python -m coordpf.cli train "$@" > "$out.log" 2>&1 &
}

mkdir -p "$OUT"
case "${1:-}" in
    nominal)
        for s in $SEEDS; do
            run ppo --scenario paper --timesteps 1000000 --seed "$s" --config $R/v1.json \
                "${COMMON[@]}" --out "$OUT/c_ppo_s$s"
            run ppo --scenario paper --timesteps 1000000 --seed "$s" --config $R/v1_residual.json \
                "${COMMON[@]}" --out "$OUT/c_rppo_s$s"
            run sac --scenario paper --timesteps 100000 --seed "$s" --config $R/v1.json \
                "${COMMON[@]}" --set eval.freq=50000 --out "$OUT/c_sac_s$s"
            run sac --scenario paper --timesteps 100000 --seed "$s" --config $R/v1_residual.json \
                "${COMMON[@]}" --set eval.freq=50000 --out "$OUT/c_rsac_s$s"
        done ;;
    conditions)
        for s in $SEEDS; do
            run ppo --scenario paper_current --timesteps 1000000 --seed "$s" \
                --config $R/v1_residual_conditions.json "${COMMON[@]}" --out "$OUT/cond_s$s"
        done ;;
    link)
        for s in $SEEDS; do
            run ppo --scenario paper_lossy --timesteps 1000000 --seed "$s" \
                --config $R/v1_residual_link.json "${COMMON[@]}" --out "$OUT/link_s$s"
        done ;;
    current)
        for s in $SEEDS; do
            run ppo --scenario paper_current --timesteps 1000000 --seed "$s" \
                --config $R/v1_residual_current.json "${COMMON[@]}" --out "$OUT/cur_s$s"
        done ;;
    integral)
        INT=(--set residual.integral=true --set eval.select_by=formation_rms_last_half)
        for s in $SEEDS; do
            run ppo --scenario paper_auv --timesteps 2000000 --seed "$s" \
                --config $R/v1_residual_auv_current.json "${COMMON[@]}" "${INT[@]}" --out "$OUT/auvint2_s$s"
            run ppo --scenario paper_current --timesteps 2000000 --seed "$s" \
                --config $R/v1_residual_current.json "${COMMON[@]}" "${INT[@]}" --out "$OUT/curint2_s$s"
        done ;;
    auv)
        for s in $SEEDS; do
            run ppo --scenario paper_auv --timesteps 2000000 --seed "$s" \
                --config $R/v1_residual_auv.json "${COMMON[@]}" --out "$OUT/auv_s$s"
        done ;;
    *)
        echo "usage: bash $0 nominal|current|conditions|link|integral|auv   (env: JOBS, SEEDS, OUT)" >&2
        exit 2 ;;
esac
wait
