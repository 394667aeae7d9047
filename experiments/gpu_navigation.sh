#!/bin/bash
# The navigation comparison on one GPU, in calls that each resume from what the last one brought
# back (carry the folder $STATE, default .nav_state, holding the files of the last call's $OUT).
# On a GPU machine, after `. experiments/gpu_setup.sh`:
#   STATE=.nav_state SEEDS="7 8" bash experiments/gpu_navigation.sh "$OUT"
# 1. the classifier, unless $STATE/rescnn.tar holds it: the gpu main job at 2,048 envs, 1 training
#    and 1 test chunk, the residual CNN at one seed, and the same on the terrain's own heights
#    (ceiling=True: the privileged classifier), the tabular baselines variance and tree alone
#    ($PIPELINE_ARGS; the full-strength trees take minutes at this size) (rescnn.tar with the
#    run's report.md, config.json);
# 2. the replan benchmark, unless $STATE/bench.json holds it: LazySP with A* (the earlier
#    planner), with the sweep, and with the sweep, unobserved edges settled and the 256 nearest
#    judged at once (SPEED's accelerator settings) at 1,024 envs, each with its stages timed
#    apart (bench.json);
# 3. navigation on nav_test, $NAV_ENVS paired rollouts at each navigation seed of $SEEDS: the
#    naive planner, SuperEdge with PLANNER's settings and the hazard-map oracle ("new"; at the
#    first seed also the privileged classifier on the terrain itself); then at the first seed
#    SuperEdge never giving up ("stall": the earlier default), committing to its route after
#    $COMMIT_AFTER (default 2) turn-backs ("commit"), and with the earlier work settings (A*,
#    nothing settled or prefetched: "old"), each against the same naive rollouts (nav.tar: the
#    resume folders s<seed>/<name>, and results/s<seed>/nav_<name>.json with its figures; nav.log).
# Compiled programs are cached in /tmp/jax_cache, so that the second seed's planners load them.
set -o pipefail
out=$1
state=${STATE:-.nav_state}
seeds=${SEEDS:-7 8}
first=${seeds%% *}
envs=${NAV_ENVS:-1024}
run=/tmp/run
end=$((SECONDS + ${BUDGET:-560}))  # every step ends by then, so that the call returns its files
left() { local l=$((end - SECONDS - 10)); [ "$1" -lt "$l" ] && l=$1; echo $((l > 1 ? l : 1)); }
mkdir -p "$run" /tmp/nav
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=2
[ -f "$state/nav.tar" ] && tar xf "$state/nav.tar" -C /tmp/nav
for f in rescnn.tar config.json bench.json nav.tar nav.log; do [ -f "$state/$f" ] && cp "$state/$f" "$out/"; done
if [ -f "$state/rescnn.tar" ]; then
  mkdir -p "$run/ck" && tar xf "$state/rescnn.tar" -C "$run/ck" && cp "$state/config.json" "$run/"
else
  timeout "$(left 480)" python -m experiments.pipeline --config=experiments/configs/pipeline.py:gpu \
    --config.run_dir="$run" --config.video.enabled=False --config.collect.num_envs=2048 \
    --config.train_chunks=1 --config.test_chunks=1 --config.models=rescnn --config.train.seeds=1 \
    --config.ceiling=True ${PIPELINE_ARGS:---config.train.baselines=variance,tree} 2>&1 \
    | grep -v -i warning | tail -25 || exit 1
  mkdir -p "$run/ck/privileged" && cp -r "$run/studies/all/checkpoints/rescnn" "$run/ck/"
  cp -r "$run/studies/all/privileged/checkpoints/rescnn" "$run/ck/privileged/"
  tar cf "$out/rescnn.tar" -C "$run/ck" rescnn privileged -C "$run" report.md && cp "$run/config.json" "$out/"
fi
ck="$run/ck/rescnn"
if [ ! -f "$state/bench.json" ]; then
  timeout "$(left 200)" python -m benchmarks.bench_superedge_plan --config.classifier="$ck" --config.envs="${BENCH_ENVS:-1024}" \
    --config.variants="eval_batch=16;search=sweep,eval_batch=16;search=sweep,settle_unobserved=true,prefetch=256,eval_batch=16" \
    --config.out="$out/bench.json" 2>&1 | grep -v -i warning
fi
nav() {  # $1: seed, $2: name, then navigate keys; its results JSON and figures travel in nav.tar
  local seed=$1 name=$2; shift 2
  mkdir -p "/tmp/nav/results/s$seed"
  timeout "$(left 560)" python -m experiments.navigate --config.classifier="$ck" --config.config_from="$run/config.json" \
    --config.envs="$envs" --config.env_chunks="${NAV_CHUNKS:-2}" --config.seed="$seed" \
    --config.resume_dir="/tmp/nav/s$seed/$name" --config.out="/tmp/nav/results/s$seed/nav_$name.json" \
    ${NAV_ARGS:-} "$@" 2>&1 | grep -v -i warning | tee -a "$out/nav.log"
  local rc=$?
  tar cf "$out/nav.tar" -C /tmp/nav .
  return $rc
}
done_() { [ -f "/tmp/nav/results/s$1/nav_$2.json" ]; }
for seed in $seeds; do
  bounds=(--config.oracle_relief=0.15)
  [ "$seed" = "$first" ] && bounds+=(--config.privileged="$run/ck/privileged/rescnn")
  done_ "$seed" new || nav "$seed" new "${bounds[@]}" || exit 1
done
from=(--config.naive_from="/tmp/nav/s$first/new")
done_ "$first" stall || nav "$first" stall "${from[@]}" --config.give_up_after=0 || exit 1
done_ "$first" commit || nav "$first" commit "${from[@]}" --config.commit_after="${COMMIT_AFTER:-2}" || exit 1
done_ "$first" old || nav "$first" old "${from[@]}" --config.search=astar --config.prefetch=0 \
  --config.settle_unobserved=False --config.judgement=none
