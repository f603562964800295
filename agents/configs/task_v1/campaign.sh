#!/usr/bin/env bash
# The task-v1 ablation ladder on `paper` (docs/task_v1.md): every rung's training seeds,
# the rejected screens, and the held-out evaluation. Run from the repository root:
#
#   bash agents/configs/task_v1/campaign.sh ladder     # rungs r0..r6, seeds 0-2 (one at a time)
#   bash agents/configs/task_v1/campaign.sh screens    # the rejected / period screens, seed 0
#   bash agents/configs/task_v1/campaign.sh eval       # held-out table -> docs/task_v1/
#
# SEEDS (default "0 1 2"), RUNGS (default every rung), STEPS (default 6000000) and OUT
# (default runs/task_v1) pick what runs and where; an existing run folder is skipped, so
# an interrupted campaign resumes where it stopped. Each run folder gets wall.json
# (wall-clock and CPU seconds of the training, from /usr/bin/time).
set -euo pipefail

SEEDS=${SEEDS:-0 1 2}
RUNGS=${RUNGS:-r0_v0 r1_period r2_rollout r3_termination r4_speed r5_precision r6_progress}
SCREENS=${SCREENS:-s_huber s_no_speed s_huber_team s_speed_start s_gamma995 s_effort s_p010 s_p050 s_fixed}
STEPS=${STEPS:-6000000}
OUT=${OUT:-runs/task_v1}
C=agents/configs/task_v1
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg SDL_VIDEODRIVER=dummy

train() {  # train CONFIG SEED OUT: one training under nice, timed, skipped if done
    local cfg=$1 seed=$2 out=$3
    if [[ -f "$out/wall.json" ]]; then echo "skip $out (done)" >&2; return; fi
    rm -rf "$out"
    echo "+ coordpf train ppo --config $cfg --timesteps $STEPS --seed $seed --out $out" >&2
    /usr/bin/time -o "$out.time" -f '{"seconds": %e, "user_seconds": %U, "system_seconds": %S}' \
        nice -n 10 python -m coordpf.cli train ppo --config "$cfg" --timesteps "$STEPS" \
        --seed "$seed" --out "$out" > "$out.log" 2>&1
    mv "$out.time" "$out/wall.json"
}

mkdir -p "$OUT"
case "${1:-}" in
    ladder)
        for r in $RUNGS; do
            for s in $SEEDS; do train "$C/$r.json" "$s" "$OUT/${r}_s$s"; done
        done ;;
    screens)
        for r in $SCREENS; do train "$C/screens/$r.json" 0 "$OUT/${r}_s0"; done ;;
    eval)
        args=()
        for r in $RUNGS; do args+=(--rung "$r=$OUT/${r}_s*"); done
        python -m benchmarks.task_v1 "${args[@]}" --out docs/task_v1/ladder
        args=()
        for r in $SCREENS; do
            compgen -G "$OUT/${r}_s*" > /dev/null && args+=(--rung "$r=$OUT/${r}_s*")
        done
        if (( ${#args[@]} )); then
            python -m benchmarks.task_v1 "${args[@]}" --out docs/task_v1/screens
        fi ;;
    *)
        echo "usage: bash $0 ladder|screens|eval   (env: SEEDS, RUNGS, SCREENS, STEPS, OUT)" >&2
        exit 2 ;;
esac
