"""Physics-only MJX stepping rate of ANYmal C on a rough 201 x 201 height field.

  python -m benchmarks.bench_physics --config.envs=1,16 --config.steps=100
  python -m benchmarks.bench_physics --config.envs=1024,4096,8192 --config.steps=500 --config.out=bench_physics.json
  python -m benchmarks.bench_physics --config.envs=8192 --config.steps=500 --config.nan_calls=4 \
      --config.variants="base;iterations=2,ls_iterations=2;solver=CG;body_collision=False"

Each env has its own terrain (batched ``hfield_data``, so ``backend=warp`` is refused: MJX's
Warp implementation reads one height field for every env, see ``SceneConfig.backend``); the robots stand under PD at the
standing targets. Reports env-steps/s (one env-step = one physics step of one env), simulated seconds per
second (env-steps/s x timestep: the like-for-like rate when variants change the timestep),
the compile time and device memory, from warm calls only (the first call compiles).
``config.variants`` compares scene settings (``SceneConfig`` fields as ``key=value`` pairs joined
by commas; ``base`` is the default scene) in one run; ``config.nan_calls`` chains N further
calls from the timed state and counts the envs whose state is no longer finite after all
of them (``steps * (N + 1)`` steps in all).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import ml_collections

from experiments.common import device_memory_bytes, print_device, run_config_app, save_results, timed
from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain


def train_scene(**kw):
  """The scene of the ``train`` terrains (its height range widened to theirs, as the collector's)."""
  return sim_scene.build_scene(sim_scene.scene_config_for(terrain.load_distribution("train"), **kw))


def make_batch(scene, n_envs, seed=0):
  dist = terrain.load_distribution("train")
  sim_scene.check_distribution(dist, scene.cfg)
  keys = jax.random.split(jax.random.key(seed), n_envs)
  heights = jax.jit(jax.vmap(lambda k: terrain.sample_terrain(k, dist).heightfield.data))(keys)
  hd = jax.vmap(lambda h: sim_scene.hfield_data(h, scene.cfg))(heights)
  d = sim_scene.standing_data(scene)
  d = jax.tree.map(lambda x: jnp.broadcast_to(x, (n_envs,) + x.shape), d)
  return hd, jax.device_put(d, jax.devices()[0])


def parse_variant(text: str) -> dict:
  """``"iterations=2,solver=CG"`` -> SceneConfig overrides (``"base"``: none)."""
  fields = {f.name: f.type for f in dataclasses.fields(sim_scene.SceneConfig)}
  out = {}
  for item in [] if text.strip() == "base" else text.split(","):
    key, _, value = item.partition("=")
    key = key.strip()
    if key not in fields or not value:
      raise SystemExit(
          f"config.variants: {item!r} is not key=value with key one of {sorted(fields)}"
      )
    out[key] = (
        {"True": True, "False": False}.get(value, value)
        if key in ("solver", "body_collision")
        else type(getattr(sim_scene.SceneConfig, key))(value)
    )
  return out


def bench(n_envs, steps, overrides, nan_calls=0):
  scene = train_scene(**overrides)
  hd, d = make_batch(scene, n_envs)
  step = jax.jit(sim_scene.batched_step(scene, steps))
  compile_s, best, out = timed(step, hd, d, repeats=3)
  for _ in range(nan_calls):
    out = step(hd, out)
  finite = jnp.all(jnp.isfinite(out.qpos), axis=-1) & jnp.all(jnp.isfinite(out.qvel), axis=-1)
  nan_envs = int(jnp.sum(~finite))
  rate = n_envs * steps / best
  return {
      "envs": n_envs,
      "steps_per_call": steps,
      "variant": overrides,
      "timestep": scene.cfg.timestep,
      "compile_plus_first_call_s": compile_s,
      "warm_call_s": best,
      "env_steps_per_s": rate,
      "sim_s_per_s": rate * scene.cfg.timestep,
      "steps_checked_for_nan": steps * (nan_calls + 1),
      "nan_envs": nan_envs,
      "base_height_mean": float(jnp.mean(jnp.where(finite, out.qpos[:, 2], jnp.nan))),
      "memory": device_memory_bytes(),
  }


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "envs": "1,16",
          "steps": 100,
          "variants": "base",  # scene settings to compare, ';'-separated
          "nan_calls": 0,  # further calls before counting non-finite envs
          "out": "",  # JSON file for the rows
      }
  )


def main(args):
  variants = [parse_variant(v) for v in args.variants.split(";")]
  info = print_device()
  rows = []
  for overrides in variants:
    for n in [int(x) for x in args.envs.split(",")]:
      r = bench(n, args.steps, overrides, args.nan_calls)
      rows.append(r)
      print(
          f"{str(overrides or 'base'):40s} envs={n:6d}  env-steps/s={r['env_steps_per_s']:12.0f}  "
          f"sim-s/s={r['sim_s_per_s']:9.0f}  compile={r['compile_plus_first_call_s']:6.1f}s "
          f"nan_envs={r['nan_envs']}/{r['steps_checked_for_nan']} steps  base_z={r['base_height_mean']:.3f}  "
          f"peak_mem={r['memory'].get('peak_bytes_in_use', 0) / 2**30:.2f} GiB",
          flush=True,
      )
      save_results(args.out, info, rows)


if __name__ == "__main__":
  run_config_app(get_config(), main)
