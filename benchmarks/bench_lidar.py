"""Lidar ray-casting rate, and the cost of one scan of all envs against one control step.

  python -m benchmarks.bench_lidar --config.envs=4,16 --config.azimuths=360
  python -m benchmarks.bench_lidar --config.envs=1024,4096 --config.azimuths=360,1800 --config.out=bench_lidar.json

Every env has its own rough terrain (train distribution) and its own base pose; one scan
is one revolution of the 16-channel lidar. The physics control step (``config.substeps`` MJX
steps) is timed in the same run on the same envs, so the ratio is like for like.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections

from benchmarks.bench_physics import make_batch, train_scene
from experiments.common import device_memory_bytes, print_device, run_config_app, save_results, timed
from superedge_jax.perception import lidar
from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain

# config.variants name -> (LidarConfig.method, skip_blocks)
VARIANTS = {
    "skip": ("traverse", True),
    "plain": ("traverse", False),
    "columns": ("columns", True),
    "compact": ("compact", True),
    "tiered": ("tiered", True),
    "pooled": ("pooled", True),
}


def bench(
    n_envs, azimuths, substeps, do_physics=True, skip_blocks=True, method="traverse", max_range=15.0
):
  scene = train_scene()
  cfg = scene.cfg
  hd, d = make_batch(scene, n_envs)
  heights = hd.reshape((n_envs,) + scene.hfield_shape) * (cfg.z_max - cfg.z_min) + cfg.z_min
  lcfg = lidar.LidarConfig(azimuth_steps=azimuths, max_range=max_range, method=method)
  key = jax.random.key(0)
  pos = jnp.concatenate(
      [jax.random.uniform(key, (n_envs, 2), minval=-3, maxval=3), jnp.full((n_envs, 1), 0.6)],
      axis=1,
  )
  quat = jnp.tile(jnp.array([1.0, 0, 0, 0]), (n_envs, 1))

  def scan_all(k, h, p, q):
    keys = jax.random.split(k, h.shape[0])
    s = lidar.scan_batch(
        keys,
        terrain.HeightField(h, cfg.size, cfg.cell),
        p,
        q,
        lcfg,
        floor=cfg.z_min - cfg.base_depth,
        skip_blocks=skip_blocks,
    )  # every env's scan: vmapped, or pooled
    return s.valid.sum(), s.points

  fn = jax.jit(scan_all)
  c_s, scan_s, (n_valid, _) = timed(fn, key, heights, pos, quat)
  rays = n_envs * lcfg.rays_per_scan
  row = {
      "skip_blocks": skip_blocks,
      "method": method,
      "max_range": max_range,
      "envs": n_envs,
      "rays_per_scan": lcfg.rays_per_scan,
      "scan_compile_s": c_s,
      "scan_s": scan_s,
      "rays_per_s": rays / scan_s,
      "hit_fraction": float(n_valid) / rays,
      "memory": device_memory_bytes(),
  }
  if do_physics:
    step = jax.jit(sim_scene.batched_step(scene, substeps))
    _, step_s, _ = timed(step, hd, d)
    row.update(
        {"control_step_s": step_s, "substeps": substeps, "scan_over_control_step": scan_s / step_s}
    )
  return row


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "envs": "4,16",
          "azimuths": "360",
          "substeps": 5,
          # skip: block-skipping traversal; plain: cell by cell; columns: fixed work per ray; compact:
          # block-skipping traversal, slow rays gathered; tiered: the same, gathered in shrinking
          # batches; pooled: as tiered, the slow rays of all envs gathered together
          "variants": ",".join(VARIANTS),
          "max_range": 15.0,  # lidar max range, m (the collection uses 10)
          "out": "",  # JSON file for the rows
      }
  )


def main(args):
  info = print_device()
  rows = []
  for n in [int(x) for x in args.envs.split(",")]:
    for az in [int(x) for x in args.azimuths.split(",")]:
      for var in args.variants.split(","):
        if var not in VARIANTS:
          raise SystemExit(f"unknown config.variants entry {var!r} ({', '.join(VARIANTS)})")
        method, skip_blocks = VARIANTS[var]
        r = bench(
            n, az, args.substeps, skip_blocks=skip_blocks, max_range=args.max_range, method=method
        )
        rows.append(r)
        print(
            f"{var:7s} envs={n:5d} rays/scan={r['rays_per_scan']:6d}  rays/s={r['rays_per_s']:.3e}  scan={r['scan_s'] * 1e3:8.2f} ms "
            f"control_step={r['control_step_s'] * 1e3:8.2f} ms  scan/step={r['scan_over_control_step']:.2f}  "
            f"hits={r['hit_fraction']:.2f}",
            flush=True,
        )
        save_results(
            args.out, info, rows
        )  # after every row: a run stopped at its time limit keeps them


if __name__ == "__main__":
  run_config_app(get_config(), main)
