"""Physics-only MJX stepping rate of ANYmal C on a rough 201 x 201 height field.

  python experiments/bench_physics.py --envs 1,16 --steps 100
  python experiments/bench_physics.py --envs 1024,4096,8192 --steps 500 --out bench_physics.json

Each env has its own terrain (batched ``hfield_data``); the robots stand under PD at the
standing targets. Reports env-steps/s (one env-step = one physics step of one env), the
compile time and device memory, from warm calls only (the first call compiles).
"""
from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from experiments.common import device_memory_bytes, print_device, save_results, timed
from superedge_jax import scene as S
from superedge_jax import terrain as T


def train_scene(**kw):
  """The scene of the ``train`` terrains (its height range widened to theirs, as the collector's)."""
  return S.build_scene(S.scene_config_for(T.load_distribution("train"), **kw))


def make_batch(scene, n_envs, seed=0):
  dist = T.load_distribution("train")
  S.check_distribution(dist, scene.cfg)
  keys = jax.random.split(jax.random.key(seed), n_envs)
  heights = jax.jit(jax.vmap(lambda k: T.sample_terrain(k, dist).heightfield.data))(keys)
  hd = jax.vmap(lambda h: S.hfield_data(h, scene.cfg))(heights)
  d = S.standing_data(scene)
  d = jax.tree.map(lambda x: jnp.broadcast_to(x, (n_envs,) + x.shape), d)
  return hd, jax.device_put(d, jax.devices()[0])


def bench(n_envs, steps, iterations):
  scene = train_scene(iterations=iterations)
  hd, d = make_batch(scene, n_envs)
  step = jax.jit(S.batched_step(scene, steps))
  compile_s, best, out = timed(step, hd, d, repeats=3)
  nan_envs = int(jnp.sum(~jnp.all(jnp.isfinite(out.qpos), axis=-1)))
  rate = n_envs * steps / best
  return {"envs": n_envs, "steps_per_call": steps, "solver_iterations": iterations,
          "compile_plus_first_call_s": compile_s, "warm_call_s": best, "env_steps_per_s": rate,
          "nan_envs": nan_envs, "memory": device_memory_bytes()}


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--envs", default="1,16")
  ap.add_argument("--steps", type=int, default=100)
  ap.add_argument("--iterations", type=int, default=4)
  ap.add_argument("--out", default=None)
  args = ap.parse_args(argv)
  info = print_device()
  rows = []
  for n in [int(x) for x in args.envs.split(",")]:
    r = bench(n, args.steps, args.iterations)
    rows.append(r)
    print(f"envs={n:6d}  env-steps/s={r['env_steps_per_s']:12.0f}  compile={r['compile_plus_first_call_s']:6.1f}s "
          f"nan_envs={r['nan_envs']}  peak_mem={r['memory'].get('peak_bytes_in_use', 0) / 2**30:.2f} GiB",
          flush=True)
  save_results(args.out, info, rows)


if __name__ == "__main__":
  main()
