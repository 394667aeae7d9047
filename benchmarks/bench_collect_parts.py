"""Where the collection loop's time goes: its stages timed one by one on the same envs.

  python -m benchmarks.bench_collect_parts --config.envs=8192
  python -m benchmarks.bench_collect_parts --config.envs=4 --config.repeats=1      # CPU smoke
  python -m benchmarks.bench_collect_parts --config.envs=8192 --config.sensors=lidar,cameras,both

Each step of the loop (the methods of ``Collector.env``, a ``rollout.RolloutEnv``) is jitted on its own, vmapped over one
batch of env states (fresh rollouts, one scan in memory, one plan), timed warm and scaled
to one replan period (``control_per_replan`` control steps): the terrain draw and reset of
every env (``fresh``, as the loop does each replan), the scans of the period (lidar + memory
insert), the plan (A* and the edge height fields of the first K edges), the period's control
steps (pure pursuit, observation, policy, MJX substeps, fall / goal / stuck rules and the
masks), and physics alone (the same substeps under PD, from the standing robots as
``bench_collect``'s physics-only rows, and from the walking robots at the period's end).
Control minus physics is the control step's own overhead. What the stages leave out (scan
carries, sampling, bookkeeping) is the full loop's period (``bench_collect``) minus their sum.
``config.sensors`` (comma list of lidar, cameras, both) times each sensor setting's scan
(``loop.scan_all``: the lidar, the four depth cameras, or both, into the point memory); ``scan_over_control_step``
is one scan's time over one control step's.
"""

from __future__ import annotations

import dataclasses

import jax
import ml_collections

from experiments.common import run_config_app, save_results, start_policy_bench, timed
from superedge_jax.rollout import collect, loop
from superedge_jax.sim import scene
from superedge_jax.sim.locomotion import env as locomotion_env


def bench(policy, n_envs, lidar_every, azimuths, repeats, lidar_method="pooled", sensors="lidar"):
  base = collect.CollectConfig()
  cfg = dataclasses.replace(
      base,
      num_envs=n_envs,
      lidar_every=lidar_every,
      sensors=sensors,
      lidar=dataclasses.replace(base.lidar, azimuth_steps=azimuths, method=lidar_method),
  )
  col = collect.make_collector(policy, cfg)
  env = col.env
  n_ctrl = cfg.control_per_replan
  n_sub = locomotion_env.EnvConfig().n_substeps  # the collector's physics substeps per control step
  keys = jax.random.split(jax.random.key(0), n_envs)
  fresh = jax.jit(jax.vmap(lambda k: env.reset(k, 0)[0]))
  lidar = jax.jit(
      lambda s, j=0: loop.scan_all(env, s, j)
  )  # every env's scan: vmapped, or pooled (lidar.method)
  plan = jax.jit(jax.vmap(lambda s: env.plan(s)[0]))

  def period(s):
    return jax.lax.scan(lambda c, _: (env.control_step(c), None), s, None, length=n_ctrl)[0]

  control = jax.jit(jax.vmap(period))
  physics = jax.jit(scene.batched_step(col.scene, n_sub * n_ctrl))
  rows = {}
  c, t, s = timed(fresh, keys, repeats=repeats)
  rows["fresh"] = (c, t)
  c, t, s = timed(lidar, s, repeats=repeats)
  one_scan = t
  rows["scan"] = (c, t * (n_ctrl // lidar_every))
  c, t, s = timed(plan, s, repeats=repeats)
  rows["plan"] = (c, t)
  c, t, s_walk = timed(control, s, repeats=repeats)
  rows["control"] = (c, t)
  c, t, _ = timed(physics, s.hdata, s.data, repeats=repeats)
  rows["physics"] = (c, t)
  # the same substeps from the walking robots at the period's end (their last joint targets held):
  # MJX's solver stops early once converged, so standing robots may step faster than walking ones
  c, t, _ = timed(physics, s_walk.hdata, s_walk.data, repeats=repeats)
  rows["physics_walking"] = (c, t)  # same shapes: its first call reuses the compiled physics
  stages = rows["fresh"][1] + rows["scan"][1] + rows["plan"][1] + rows["control"][1]
  per_replan = {k: v[1] for k, v in rows.items()}
  per_replan["control_minus_physics"] = rows["control"][1] - rows["physics"][1]
  per_replan["control_minus_physics_walking"] = rows["control"][1] - rows["physics_walking"][1]
  per_replan["stages_sum"] = stages
  rays = {"lidar": cfg.lidar.rays_per_scan, "cameras": cfg.cameras.rays_per_frame}
  rays["both"] = rays["lidar"] + rays["cameras"]
  return {
      "envs": n_envs,
      "lidar_every": lidar_every,
      "lidar_method": lidar_method,
      "sensors": sensors,
      "rays_per_scan": rays[sensors],
      "control_steps_per_replan": n_ctrl,
      "seconds_per_replan": per_replan,
      "scan_over_control_step": one_scan / (rows["control"][1] / n_ctrl),
      "compile_s": {k: v[0] for k, v in rows.items()},
      "share_of_stages": {k: per_replan[k] / stages for k in ("fresh", "scan", "plan", "control")},
      "stages_over_physics": stages / rows["physics"][1],
  }


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "envs": "4",
          "lidar_every": 25,
          "azimuths": 180,
          "repeats": 3,
          "lidar_method": "pooled",  # the lidar caster (pooled, tiered, compact, ...)
          "sensors": "lidar",  # comma list of the scan's sensors: lidar, cameras, both
          "policy": "",  # locomotion policy .npz ("": the shipped one)
          "out": "",  # JSON file for the rows
      }
  )


def main(args):
  info, policy = start_policy_bench(args)
  rows = []
  sensors = args.sensors.split(",")
  bad = [x for x in sensors if x not in collect.SENSORS]
  if bad:
    raise SystemExit(f"config.sensors: {bad} not among {collect.SENSORS}")
  for n in [int(x) for x in args.envs.split(",")]:
    for sensor in sensors:
      r = bench(policy, n, args.lidar_every, args.azimuths, args.repeats, args.lidar_method, sensor)
      rows.append(r)
      sec = r["seconds_per_replan"]
      print(
          f"envs={n:5d} sensors={sensor:7s} per replan period (s): "
          + "  ".join(f"{k} {v:.4f}" for k, v in sec.items())
          + f"  stages/physics {r['stages_over_physics']:.2f}  scan/control step {r['scan_over_control_step']:.2f}",
          flush=True,
      )
    save_results(args.out, info, rows)


if __name__ == "__main__":
  run_config_app(get_config(), main)
