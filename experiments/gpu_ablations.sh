#!/bin/bash
# The training-only ablations and the navigation with a variant's classifier, on a GPU machine
# after `. experiments/gpu_setup.sh`:  bash experiments/gpu_ablations.sh "$OUT"
# 1. experiments.ablations on the gpu preset cut to one call (2048 envs, 3 + 1 chunks, 10
#    epochs): base, fall_labels (fall-only labels), no_counts (without the point-count channel:
#    rescnn reads it) and regression (cost regression), all on base's dataset.
# 2. (NAV_ENVS > 0) navigation on nav_test with NAV_VARIANT's CNN (default fall_labels): naive and a sweep of the
#    risk weight (NAV_WEIGHTS, default 20,100) and block threshold (NAV_THRESHOLDS, 0.5,0.1), every pair.
# Both steps resume from $ROOT, so the same command run again on the same machine goes on
# where the last one stopped. Writes abl.log, ablations.json/.md, variants.tar (each variant's
# config.json, metrics.json, report.md, figures and checkpoints: enough to navigate elsewhere), nav_<variant>_<model>.json, nav_<variant>.log.
# PRESET (default gpu; tiny for a CPU smoke), ABL_ENVS, TRAIN_CHUNKS, TEST_CHUNKS, EPOCHS (default 2048, 3, 1, 10) size the collection and training
# (a smaller one fits a single call); NAV_MODEL (default cnn) names the checkpoint the navigation reads (counts_cnn trains cnn_counts).
# EXAMPLES=1: the navigation also writes each planner's labelled edges ($root/$v/nav_examples_$m/<planner>,
# the naive planner's taken with its record from another model's folder whose run wrote them), and the
# variant's classifiers are scored on each planner's own edges (eval_<planner>_<variant>_<model>.json):
# does test AUC rank the models as navigation does, on the edges the planner leads over?
# BOUND_ENVS > 0: the label-noise bound (experiments.label_bound) on the test terrain with that many
# envs per round (BOUND_WARMUPS, default 1,3,6,10, one round each), beside the classifiers of the
# variants BOUND_RUN (default base) and BOUND_PRIVILEGED (default privileged); writes bound.json.
# The GPU-sized forms of the CPU studies in docs/results.md (variants combine with '+'):
#   the classifier's ceiling: the same models on the observed and on the terrain's own heights, under
#   the paper's corridor labels and the blame labels (all four on one dataset; no navigation):
#   VARIANTS=base,privileged,blame_labels,privileged+blame_labels MODELS=cnn BOUND_ENVS=2048 bash experiments/gpu_ablations.sh "$OUT"
#   the count channel on the paper's CNN, with the voxel memory and the tilted lidar on pits:
#   VARIANTS=pits_pitch20+voxel,pits_pitch20+voxel+counts_cnn MODELS=cnn NAV_ENVS=1024 NAV_MODEL=cnn_counts \
#     NAV_VARIANT=pits_pitch20+voxel+counts_cnn NAV_WEIGHTS=20 NAV_THRESHOLDS=0.5 bash experiments/gpu_ablations.sh "$OUT"
#   the count channel on rescnn; in the same root it reuses the first command's dataset (a finished
#   variant asked for other MODELS trains only the new ones; the naive navigation is taken from the cnn's):
#   VARIANTS=pits_pitch20+voxel,pits_pitch20+voxel+no_counts MODELS=rescnn NAV_ENVS=1024 \
#     NAV_MODEL=rescnn NAV_VARIANT=pits_pitch20+voxel NAV_WEIGHTS=20 NAV_THRESHOLDS=0.5 bash experiments/gpu_ablations.sh "$OUT"
set -o pipefail
out=$1
root=${ROOT:-runs/abl}
timeout "${ABL_LIMIT:-540}" python -m experiments.ablations --config=experiments/configs/ablations.py:"${PRESET:-gpu}" \
  --config.root="$root" --config.variants="${VARIANTS:-base,fall_labels,no_counts,regression}" \
  --config.pipeline.collect.num_envs="${ABL_ENVS:-2048}" --config.pipeline.train_chunks="${TRAIN_CHUNKS:-3}" \
  --config.pipeline.test_chunks="${TEST_CHUNKS:-1}" --config.pipeline.models="${MODELS:-cnn,mlp,rescnn}" \
  --config.pipeline.train.epochs="${EPOCHS:-10}" 2>&1 | grep -v -i warn | tee -a "$out/abl.log"
rc=$?
cp "$root"/ablations.json "$root"/ablations.md "$out/" 2>/dev/null
tar cf "$out/variants.tar" -C "$root" $(cd "$root" && ls -d */config.json */metrics.json */report.md */dataset_summary.json */studies/all/figures */studies/all/checkpoints 2>/dev/null)
[ $rc -eq 0 ] || { echo "ablations stopped (exit $rc); the same command resumes them from $root"; exit $rc; }
if [ "${BOUND_ENVS:-0}" -gt 0 ]; then  # the label-noise bound beside the observed and privileged models
  timeout "${BOUND_LIMIT:-240}" python -m experiments.label_bound --config=experiments/configs/label_bound.py:gpu \
    --config.run="$root/${BOUND_RUN:-base}" --config.privileged_run="$root/${BOUND_PRIVILEGED:-privileged}" \
    --config.models="${MODELS:-cnn}" --config.envs="$BOUND_ENVS" --config.warmups="${BOUND_WARMUPS:-1,3,6,10}" \
    --config.out="$root/bound" 2>&1 | grep -v -i warn | tee -a "$out/bound.log"
  cp "$root/bound/bound.json" "$out/" 2>/dev/null
fi
[ "${NAV_ENVS:-0}" -gt 0 ] || exit 0
v=${NAV_VARIANT:-fall_labels}
m=${NAV_MODEL:-cnn}
shared=$(for d in "$root/$v"/nav_sweep_*; do [ -d "$d" ] && [ "$d" != "$root/$v/nav_sweep_$m" ] && echo "$d"; done | paste -sd,)
exflag=""
[ "${EXAMPLES:-0}" = 1 ] && exflag="--config.examples_dir=$root/$v/nav_examples_$m"
timeout "${NAV_LIMIT:-540}" python -m experiments.navigate --config.classifier="$root/$v/studies/all/checkpoints/$m" \
  --config.config_from="$root/$v" --config.envs="$NAV_ENVS" --config.replans="${NAV_REPLANS:-60}" \
  --config.terrain="${NAV_TERRAIN:-nav_test}" --config.risk_weight="${NAV_WEIGHTS:-20,100}" \
  --config.block_threshold="${NAV_THRESHOLDS:-0.5,0.1}" --config.out="$out/nav_${v}_$m.json" \
  --config.resume_dir="$root/$v/nav_sweep_$m" --config.naive_from="$shared" $exflag 2>&1 | grep -v -i warning | \
  tee -a "$out/nav_$v.log"
rc=$?
[ $rc -eq 0 ] || exit $rc
[ "${EXAMPLES:-0}" = 1 ] || exit 0
ex="$root/$v/nav_examples_$m"
for p in "$ex"/*/; do
  p=$(basename "$p")
  python -m experiments.evaluate --config.run="$root/$v" --config.on="$ex/$p" --config.out="$root/$v/eval_${p}_$m" 2>&1 | \
    grep -v -i warn | tee -a "$out/nav_$v.log" && cp "$root/$v/eval_${p}_$m/metrics.json" "$out/eval_${p}_${v}_$m.json"
done
