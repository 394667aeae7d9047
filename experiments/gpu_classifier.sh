#!/bin/bash
# The classifier at GPU size in resumable steps: the GPU-collected dataset (gpu_dataset.sh,
# its chunks resumed on the same machine, exported to OUT once), the validation-split
# comparison of VARIANTS over the seeds (select_gpu.json) and the learning curve's large end
# (curve_gpu.json), each resuming from the JSON rows in STATE (a folder holding the last run's
# OUT files; its train/ and test/ exports, when there, stand in for a new collection). On a
# GPU machine after `. experiments/gpu_setup.sh`:
#   STATE=.gpu_state bash experiments/gpu_classifier.sh "$OUT"
out=$1
state=${STATE:-}
work=${WORK:-/tmp/gpu_dataset}
log="$out/gpu_classifier.log"
if [ -n "$state" ] && [ -f "$state/train/chunk_00000.npz" ] && [ ! -f "$work/exported" ]; then
  mkdir -p "$work" && cp -r "$state/train" "$state/test" "$work/" && touch "$work/exported"
  echo "dataset from $state (a previous run's export)" | tee -a "$log"
elif [ ! -f "$work/exported" ]; then
  WORK="$work" bash experiments/gpu_dataset.sh "$out" && touch "$work/exported"
else
  echo "dataset in $work (exported before)" | tee -a "$log"
fi
data="--config.data.source=dataset --config.data.train_path=$work/train --config.data.test_path=$work/test"
for f in select_gpu.json curve_gpu.json; do
  [ -n "$state" ] && [ -f "$state/$f" ] && cp "$state/$f" "$out/$f"
done
timeout "${SELECT_LIMIT:-300}" python -m experiments.select_classifier --config=experiments/configs/selection.py \
  $data --config.train.batch_size=512 --config.out="$out/select_gpu.json" \
  --config.variants="${VARIANTS:-paper:spec.encoding=paper,spec.stats=false,train.augment=none,train.dropout=0.0;masked:spec.stats=false,train.augment=none,train.dropout=0.0;stats:train.augment=none,train.dropout=0.0;mirror:train.augment=mirror,train.dropout=0.0;mirror_drop:train.augment=mirror,train.dropout=0.3}" \
  2>&1 | grep -v -i warn | tee -a "$log"
timeout "${CURVE_LIMIT:-400}" python -m experiments.learning_curve --config=experiments/configs/selection.py \
  $data --config.train.batch_size=512 --config.out="$out/curve_gpu.json" ${CURVE_ARGS:-} \
  --config.sizes="${SIZES:-20000,50000,100000,1000000}" --config.heights="${HEIGHTS:-observed,true}" \
  2>&1 | grep -v -i warn | tee -a "$log"
