#!/bin/bash
# The GPU speed benchmarks of docs/benchmarks.md, each under its own time limit; on a GPU machine
# after `. experiments/gpu_setup.sh`:  bash benchmarks/gpu_bench.sh "$OUT"
# 1. physics8192.json/.log: physics-only stepping of 8192 envs under the scene settings in
#    PHYSICS_VARIANTS (';'-separated SceneConfig overrides), NaN envs counted after 2,000 steps;
# 2. lidar8192.json/.log: one scan of 8192 envs (16 x 180 rays, 10 m, as the collection) with
#    each caster in LIDAR_VARIANTS;
# 3. collect8192.json/.log: the full loop against physics-only at 8192 envs for each
#    caster:reset_fraction in COLLECT_VARIANTS.
# A step cut off by its limit (PHYSICS_LIMIT, LIDAR_LIMIT, COLLECT_LIMIT seconds) leaves the rows it finished.
out=$1
run() { local limit=$1 name=$2; shift 2
  timeout "$limit" python -m "$@" --out "$out/$name.json" 2>&1 | grep -v -i warn | tee "$out/$name.log"; }
run "${PHYSICS_LIMIT:-260}" physics8192 benchmarks.bench_physics --envs 8192 --steps 500 --nan_calls 3 \
  --variants "${PHYSICS_VARIANTS:-base;iterations=2,ls_iterations=2;body_collision=False;iterations=2,ls_iterations=2,body_collision=False;solver=CG}"
run "${LIDAR_LIMIT:-100}" lidar8192 benchmarks.bench_lidar --envs 8192 --azimuths 180 --max_range 10 \
  --variants "${LIDAR_VARIANTS:-compact,tiered,pooled,columns}"
run "${COLLECT_LIMIT:-200}" collect8192 benchmarks.bench_collect --envs 8192 --replans 10 --azimuths 180 \
  --variants "${COLLECT_VARIANTS:-pooled:0.0625,pooled:0}"
