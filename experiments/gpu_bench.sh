#!/bin/bash
# The GPU benchmarks still owed, most needed first, each under its own time limit; on the lent
# GPU machine after `. experiments/gpu_setup.sh`:  bash experiments/gpu_bench.sh "$OUT"
# Writes lidar_cols.json/.log (the three casters at the collection's 16 x 180, 10 m),
# lidar.json/.log (the 4096 x 16 x 1800 row, traversal and compacted), collect.json/.log
# (full loop against physics-only, 512-8192 envs). A killed step leaves the rows it finished.
out=$1
timeout 100 python -m experiments.bench_lidar --envs 4096 --azimuths 180 --max_range 10 --variants skip,compact,columns \
  --out "$out/lidar_cols.json" 2>&1 | grep -v -i warn | tee "$out/lidar_cols.log"
timeout 100 python -m experiments.bench_lidar --envs 4096 --azimuths 1800 --variants compact,skip --out "$out/lidar.json" 2>&1 \
  | grep -v -i warn | tee "$out/lidar.log"
timeout 340 python -m experiments.bench_collect --envs 512,2048,8192 --replans 10 --azimuths 180 --out "$out/collect.json" 2>&1 \
  | grep -v -i warn | tee "$out/collect.log"
