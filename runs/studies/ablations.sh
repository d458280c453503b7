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
  for net in reg aem taem; do $FC train $net --calibrate-only --promote; done
  $FC train mpn --calibrate-only --promote
  $FC train mpn --variant paper --calibrate-only --promote
  touch "$OUT/recalibrated"
fi

# 2. The obstacle head of the shipped 4cnet (BCE + Dice, from unet-reg's weights).
if [ ! -f $W/obstacle_head_small.json ]; then
  echo "$(stamp) obstacle head"
  $FC train obstacle --minutes "${HEAD_MINUTES:-15}" --steps 100000 --promote
fi

# 3. Table I on the test maps (4cnet-nohead = 4cnet without the head, for its effect).
if [ ! -f runs/out/eval/table1/table.md ] || [ runs/out/eval/table1/table.md -ot $W/obstacle_head_small.json ]; then
  echo "$(stamp) table I"
  $FC eval --methods inpaint,db,aem,taem,unet-reg,4cnet-paper,4cnet-nohead,4cnet --reference 4cnet \
    --data data/small --split test --csp 0.25,0.5,1.0 --limit 300 --out runs/out/eval/table1 --no-progress
fi

# 4. MPN variants, each MINUTES of training. The 4cnet recipe (residual refinement of
#    unet-reg) with each loss; then the paper recipe (no prior), where loss and architecture
#    matter from the first step, with each loss and the Table III ablations.
mpn_run() {  # variant (4cnet | paper), name, extra train args...
  local variant=$1 name=$2; shift 2
  local dir=$OUT/$([ "$variant" = 4cnet ] && echo mpn || echo paper)-$name
  # What each variant loads besides its MPN (4cnet-paper loads a CN, which changes no metric).
  local deps=$W/unet_reg_small.* stem=mpn methods=4cnet-nocn,unet-reg
  if [ "$variant" = paper ]; then deps=$W/cn_small.* stem=mpn_paper methods=4cnet-paper; fi
  if [ ! -f "$dir/eval/table.md" ]; then
    echo "$(stamp) mpn $variant $name"
    mkdir -p "$dir/weights"
    cp $W/traj_encoder_small.* $deps "$dir/weights/"
    if [ ! -f "$dir/weights/${stem}_small.json" ]; then
      $FC train mpn --variant "$variant" --minutes "$MINUTES" --steps 100000 \
        --weights-dir "$dir/weights" --run-dir "$dir/train" --resume --promote "$@"
    fi
    $FC eval --methods "$methods" --reference "${methods%%,*}" --weights-dir "$dir/weights" \
      --data data/small --split test --csp 1.0 --limit 300 --out "$dir/eval" --no-progress
  fi
}
mpn_run 4cnet loss-mse --loss mse
mpn_run 4cnet loss-lpips-sobel --loss lpips-sobel
mpn_run 4cnet loss-pseudo-huber --loss pseudo-huber
mpn_run paper loss-lpips-sobel --loss lpips-sobel
mpn_run paper loss-mse --loss mse
mpn_run paper loss-pseudo-huber --loss pseudo-huber
mpn_run paper depth2 --loss lpips-sobel --channels 32,32
mpn_run paper depth4 --loss lpips-sobel --channels 32,32,64,64
mpn_run paper no-traj --loss lpips-sobel --cond none
mpn_run paper concat --loss lpips-sobel --cond concat

# 5. CN depth (Table IV) on the shipped MPN's D_PM.
for depth in 2 4 6; do
  dir=$OUT/cn-depth$depth
  if [ ! -f "$dir/weights/cn_small.json" ]; then
    echo "$(stamp) cn depth $depth"
    mkdir -p "$dir/weights"
    cp $W/mpn_small.* $W/traj_encoder_small.* "$dir/weights/"
    $FC train cn --cn-depth "$depth" --minutes "$CN_MINUTES" --steps 100000 --weights-dir "$dir/weights" \
      --run-dir "$dir/train" --resume --promote
  fi
done

# 6. Quality against sampling steps.
if [ ! -f benchmarks/out/mpn_steps.json ] || [ benchmarks/out/mpn_steps.json -ot "$OUT/recalibrated" ]; then
  echo "$(stamp) mpn steps"
  $PY -m benchmarks.mpn_steps --n 200
fi
echo "$(stamp) done"
