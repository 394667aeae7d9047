#!/bin/bash
# One GPU call of the main job's gpu preset (or $PRESET), then the navigation comparison with its CNN.
# On a GPU machine, after `. experiments/gpu_setup.sh`:
#   NAV_ENVS=1024 NAV_CHUNKS=2 bash experiments/gpu_study.sh "$OUT" --config.collect.num_envs=2048 --config.train_chunks=3
# Each step runs under its own limit (PIPE_LIMIT, NAV_LIMIT seconds) so that a command with a
# wall-clock limit ends with its logs; both steps resume from $RUN_DIR, so the same command
# run again on the same machine goes on where the last one stopped. Writes into the output folder (8 files at most): pipeline.log, report.md,
# metrics.json, dataset_summary.json, figures.tar, cnn.tar (the CNN checkpoint), nav.json, nav.log.
# NAV_ARGS adds navigate config keys, e.g. NAV_ARGS="--config.terrain=nav_test --config.risk_weight=4,20". The
# fall-only study together with the training-only ablations is experiments/gpu_ablations.sh;
# the fall-only study alone:
#   RUN_DIR=runs/gpu_fall NAV_ENVS=1024 NAV_ARGS="--config.terrain=nav_test --config.risk_weight=4,20" bash experiments/gpu_study.sh \
#     "$OUT" --config.collect.num_envs=2048 --config.train_chunks=3 --config.test_chunks=1 \
#     --config.models=cnn,one_conv,mlp,linear --config.train.epochs=10 --config.train.label=fall
set -o pipefail
out=$1; shift
run=${RUN_DIR:-runs/gpu}
timeout "${PIPE_LIMIT:-540}" python -m experiments.pipeline --config=experiments/configs/pipeline.py:"${PRESET:-gpu}" \
  --config.run_dir="$run" --config.video.enabled=False "$@" 2>&1 | grep -v -i warning | tee -a "$out/pipeline.log"
rc=$?
[ $rc -eq 0 ] || { echo "pipeline stopped (exit $rc); the same command resumes it from $run"; exit $rc; }
cp "$run/report.md" "$run/metrics.json" "$run/dataset_summary.json" "$out/"
tar cf "$out/figures.tar" -C "$run" $(cd "$run" && ls -d studies/*/figures)
tar cf "$out/cnn.tar" -C "$run/studies/all/checkpoints" cnn
[ "${NAV_ENVS:-0}" -gt 0 ] || exit 0
timeout "${NAV_LIMIT:-540}" python -m experiments.navigate --config.classifier="$run/studies/all/checkpoints/cnn" \
  --config.envs="$NAV_ENVS" --config.replans="${NAV_REPLANS:-60}" --config.env_chunks="${NAV_CHUNKS:-1}" \
  --config.out="$out/nav.json" --config.resume_dir="$run/nav" ${NAV_ARGS:-} 2>&1 \
  | grep -v -i warning | tee -a "$out/nav.log"
