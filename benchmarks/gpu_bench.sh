#!/bin/bash
# The GPU speed benchmarks of docs/benchmarks.md, each under its own time limit; on a GPU machine
# after `. experiments/gpu_setup.sh`:  bash benchmarks/gpu_bench.sh "$OUT"
# 1. physics8192.json/.log: physics-only stepping of 8192 envs under the scene settings in
#    PHYSICS_VARIANTS (';'-separated SceneConfig overrides), NaN envs counted after 2,000 steps;
# 2. lidar8192.json/.log: one scan of 8192 envs (16 x 180 rays, 10 m, as the collection) with
#    each caster in LIDAR_VARIANTS;
# 3. collect8192.json/.log: the full loop against physics-only at 8192 envs for each
#    caster:reset_fraction in COLLECT_VARIANTS;
# 4. parts8192.json/.log: the loop's stages at 8192 envs for each scan setting in SENSORS
#    (lidar, the four depth cameras, both): the scan's cost against a control step.
# STEPS (default physics,lidar,collect,parts) picks the steps. A step cut off by its limit
# (PHYSICS_LIMIT, LIDAR_LIMIT, COLLECT_LIMIT, PARTS_LIMIT seconds) leaves the rows it finished.
out=$1
steps=",${STEPS:-physics,lidar,collect,parts},"
run() { local limit=$1 name=$2; shift 2
  case "$steps" in *",${name%8192},"*) ;; *) return 0;; esac
  timeout "$limit" python -m "$@" --config.out="$out/$name.json" 2>&1 | grep -v -i warn | tee "$out/$name.log"; }
run "${PHYSICS_LIMIT:-220}" physics8192 benchmarks.bench_physics --config.envs=8192 --config.steps=500 \
  --config.nan_calls=3 \
  --config.variants="${PHYSICS_VARIANTS:-base;iterations=2,ls_iterations=2;body_collision=False;iterations=2,ls_iterations=2,body_collision=False;solver=CG}"
run "${LIDAR_LIMIT:-80}" lidar8192 benchmarks.bench_lidar --config.envs=8192 --config.azimuths=180 \
  --config.max_range=10 --config.variants="${LIDAR_VARIANTS:-compact,tiered,pooled,columns}"
run "${COLLECT_LIMIT:-170}" collect8192 benchmarks.bench_collect --config.envs=8192 --config.replans=10 \
  --config.azimuths=180 --config.variants="${COLLECT_VARIANTS:-pooled:0.0625,pooled:0}"
run "${PARTS_LIMIT:-110}" parts8192 benchmarks.bench_collect_parts --config.envs=8192 --config.repeats=2 \
  --config.sensors="${SENSORS:-lidar,cameras,both}"
