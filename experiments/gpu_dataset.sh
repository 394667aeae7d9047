#!/bin/bash
# A GPU-collected edge dataset for CPU work: training edges on the training mixture and test
# edges on the held-out terrains, each collected as the main job collects (edge-aligned
# patches), exported as whole rollouts in compressed chunks that fit the output folder's
# limits (TRAIN_FILES + TEST_FILES files of at most 15.5 MB, one log). On a GPU machine after
# `. experiments/gpu_setup.sh`:  bash experiments/gpu_dataset.sh "$OUT"
out=$1
log="$out/gpu_dataset.log"
work=${WORK:-/tmp/gpu_dataset}
common="--config.collect.num_envs=${ENVS:-1024} --config.collect.replans_per_chunk=${REPLANS:-40}"
common="$common --config.edges.frame=edge"
collect() { python -m experiments.collect "$@" $common 2>&1 | grep -v -i warn | tail -n 30 | tee -a "$log"; }
collect --config.out="$work/train" --config.num_chunks="${TRAIN_CHUNKS:-2}" --config.seed=0
collect --config.out="$work/test" --config.num_chunks="${TEST_CHUNKS:-1}" --config.seed=1 --config.collect.terrain=test
for split in train test; do
  files=${TRAIN_FILES:-3}; [ "$split" = test ] && files=${TEST_FILES:-1}
  python -m experiments.export_dataset --config.src="$work/$split" --config.dst="$out/$split" \
    --config.max_mb=15.5 --config.files="$files" 2>&1 | tee -a "$log"
done
