#!/usr/bin/env bash
# The issue-5 study on the small preset: recalibration of the shipped weights on the
# validation maps, Table I on the test maps, the MPN loss comparison (Eq. 13 LPIPS+Sobel vs
# MSE vs pseudo-Huber), the MPN ablations of Table III and the CN depths of Table IV (all at
# one equal CPU budget per run), and quality against sampling steps.
#
#   nohup bash runs/studies/ablations.sh > runs/out/ablations/log.txt 2>&1 &
#
# Resumable: a step whose result file exists is skipped. MINUTES (default 5) is the training
# budget of each MPN run, CN_MINUTES (default 3) of each CN run.
set -euo pipefail
cd "$(dirname "$0")/../.."
FC=${FC:-.venv/bin/fourcnet}
PY=${PY:-.venv/bin/python}
OUT=runs/out/ablations
MINUTES=${MINUTES:-5}
CN_MINUTES=${CN_MINUTES:-3}
W=assets/weights
mkdir -p "$OUT"
stamp() { date -u +%H:%M:%S; }

# 1. Shipped weights: obstacle thresholds calibrated on the validation maps.
if [ ! -f "$OUT/recalibrated" ]; then
  for net in reg aem taem; do $FC train $net --calibrate-only; done
  $FC train mpn --calibrate-only
  $FC train mpn --variant paper --calibrate-only
  touch "$OUT/recalibrated"
fi

# 2. Table I on the test maps.
if [ ! -f runs/out/eval/table1/table.md ] || [ runs/out/eval/table1/table.md -ot "$OUT/recalibrated" ]; then
  echo "$(stamp) table I"
  $FC eval --methods inpaint,db,aem,taem,unet-reg,4cnet-paper,4cnet --reference 4cnet \
    --data data/small --split test --csp 0.25,0.5,1.0 --limit 300 --out runs/out/eval/table1 --no-progress
fi

# 3. The obstacle head of the shipped 4cnet (BCE + Dice, from unet-reg's weights), then
#    Table I again with it (4cnet-nohead = the MPN's own obstacles, for its effect).
if [ ! -f $W/obstacle_head_small.json ]; then
  echo "$(stamp) obstacle head"
  $FC train obstacle --minutes "${HEAD_MINUTES:-15}" --steps 100000
fi
if [ ! -f runs/out/eval/table1-head/table.md ]; then
  echo "$(stamp) table I with the obstacle head"
  $FC eval --methods inpaint,db,aem,taem,unet-reg,4cnet-paper,4cnet-nohead,4cnet --reference 4cnet \
    --data data/small --split test --csp 0.25,0.5,1.0 --limit 300 --out runs/out/eval/table1-head --no-progress
fi

# 4. MPN variants, each MINUTES of training. The 4cnet recipe (residual refinement of
#    unet-reg) with each loss; then the paper recipe (no prior), where loss and architecture
#    matter from the first step, with each loss and the Table III ablations.
mpn_run() {  # name, extra train args...
  local name=$1; shift
  local dir=$OUT/mpn-$name
  if [ ! -f "$dir/eval/table.md" ]; then
    echo "$(stamp) mpn $name"
    mkdir -p "$dir/weights"
    cp $W/traj_encoder_small.* $W/unet_reg_small.* "$dir/weights/"
    $FC train mpn --variant 4cnet --minutes "$MINUTES" --steps 100000 --weights-dir "$dir/weights" \
      --run-dir "$dir/train" "$@"
    $FC eval --methods 4cnet-nocn,unet-reg --reference 4cnet-nocn --weights-dir "$dir/weights" \
      --data data/small --split test --csp 1.0 --limit 300 --out "$dir/eval" --no-progress
  fi
}
mpn_run loss-mse --loss mse
mpn_run loss-lpips-sobel --loss lpips-sobel
mpn_run loss-pseudo-huber --loss pseudo-huber
paper_run() {  # name, extra train args...
  local name=$1; shift
  local dir=$OUT/paper-$name
  if [ ! -f "$dir/eval/table.md" ]; then
    echo "$(stamp) mpn paper $name"
    mkdir -p "$dir/weights"
    # The CN is only there because 4cnet-paper loads one (it changes no Table I metric).
    cp $W/traj_encoder_small.* $W/cn_small.* "$dir/weights/"
    if [ ! -f "$dir/weights/mpn_paper_small.json" ]; then
      $FC train mpn --variant paper --minutes "$MINUTES" --steps 100000 --weights-dir "$dir/weights" \
        --run-dir "$dir/train" "$@"
    fi
    $FC eval --methods 4cnet-paper --reference 4cnet-paper --weights-dir "$dir/weights" \
      --data data/small --split test --csp 1.0 --limit 300 --out "$dir/eval" --no-progress
  fi
}
paper_run loss-lpips-sobel --loss lpips-sobel
paper_run loss-mse --loss mse
paper_run loss-pseudo-huber --loss pseudo-huber
paper_run depth2 --loss lpips-sobel --channels 32,32
paper_run depth4 --loss lpips-sobel --channels 32,32,64,64
paper_run no-traj --loss lpips-sobel --cond none
paper_run concat --loss lpips-sobel --cond concat

# 5. CN depth (Table IV) on the shipped MPN's D_PM.
for depth in 2 4 6; do
  dir=$OUT/cn-depth$depth
  if [ ! -f "$dir/weights/cn_small.json" ]; then
    echo "$(stamp) cn depth $depth"
    mkdir -p "$dir/weights"
    cp $W/mpn_small.* $W/traj_encoder_small.* "$dir/weights/"
    $FC train cn --cn-depth "$depth" --minutes "$CN_MINUTES" --steps 100000 --weights-dir "$dir/weights" \
      --run-dir "$dir/train"
  fi
done

# 6. Quality against sampling steps.
if [ ! -f benchmarks/out/mpn_steps.json ] || [ benchmarks/out/mpn_steps.json -ot "$OUT/recalibrated" ]; then
  echo "$(stamp) mpn steps"
  $PY -m benchmarks.mpn_steps --n 200
fi
echo "$(stamp) done"
