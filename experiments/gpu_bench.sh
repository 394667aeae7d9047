#!/bin/bash
# The collection loop's GPU benchmarks, each under its own time limit; on a GPU machine
# after `. experiments/gpu_setup.sh`:  bash experiments/gpu_bench.sh "$OUT"
# Writes lidar8192.json/.log: one scan of 8192 envs (16 x 180 rays, 10 m, as the collection)
# with the per-env tiered caster against the pooled one (the slow rays of all envs gathered
# together); then collect8192.json/.log: the full loop against physics-only at 8192 envs with
# the pooled caster and the tiered one, both with terrains drawn only for the ended envs
# (reset_fraction 1/16), then the pooled one with every env drawing every replan (the
# defaults now: pooled caster, reset_fraction 0). A killed step leaves the rows it finished.
out=$1
timeout "${LIDAR_LIMIT:-120}" python -m experiments.bench_lidar --envs 8192 --azimuths 180 --max_range 10 \
  --variants tiered,pooled --out "$out/lidar8192.json" 2>&1 | grep -v -i warn | tee "$out/lidar8192.log"
timeout "${BENCH_LIMIT:-420}" python -m experiments.bench_collect --envs 8192 --replans 10 --azimuths 180 \
  --variants "${COLLECT_VARIANTS:-pooled:0.0625,tiered:0.0625,pooled:0}" --out "$out/collect8192.json" 2>&1 | grep -v -i warn | tee "$out/collect8192.log"
