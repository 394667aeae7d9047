#!/bin/bash
# The GPU benchmarks still owed, most needed first, each under its own time limit; on the lent
# GPU machine after `. experiments/gpu_setup.sh`:  bash experiments/gpu_bench.sh "$OUT"
# Writes lidar.json/.log (the 4096 x 16 x 1800 row), collect.json/.log (full loop against
# physics-only, 512-8192 envs), lidar_cols.json/.log (traversal against the column caster at
# the collection's 16 x 180, 10 m). A killed step leaves the rows it finished.
out=$1
timeout 110 python -m experiments.bench_lidar --envs 4096 --azimuths 1800 --variants skip --out "$out/lidar.json" 2>&1 \
  | grep -v -i warn | tee "$out/lidar.log"
timeout 360 python -m experiments.bench_collect --envs 512,2048,8192 --replans 10 --azimuths 180 --out "$out/collect.json" 2>&1 \
  | grep -v -i warn | tee "$out/collect.log"
timeout 90 python -m experiments.bench_lidar --envs 4096 --azimuths 180 --max_range 10 --variants skip,columns \
  --out "$out/lidar_cols.json" 2>&1 | grep -v -i warn | tee "$out/lidar_cols.log"
