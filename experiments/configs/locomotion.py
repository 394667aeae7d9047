"""Config for experiments/train_locomotion.py (Brax PPO on ANYmal C joystick).

GPU: the defaults. CPU smoke: --config.num_timesteps=0 or tiny ppo sizes.
"""

import ml_collections


def get_config():
  c = ml_collections.ConfigDict()
  c.workdir = "runs/locomotion"
  c.terrain = "locomotion"
  c.num_timesteps = 120_000_000
  c.num_evals = 61  # a checkpoint + policy.npz export every 2M steps
  c.seed = 0
  c.body_collision = False  # feet-only contacts while training (see scene/anymal_c.py)
  c.time_budget_s = 0.0  # > 0: stop cleanly at the first evaluation after this many s
  c.compile_cache = ""  # persistent XLA cache folder ("" = ~/.cache/superedge_jax/jax)
  c.ppo = ml_collections.ConfigDict(
      {
          "num_envs": 4096,
          "batch_size": 256,
          "num_minibatches": 32,
          "unroll_length": 20,
          "num_updates_per_batch": 4,
          "learning_rate": 3e-4,
          "entropy_cost": 1e-2,
          "discounting": 0.97,
          "episode_length": 1000,
          "num_eval_envs": 128,
          "policy_hidden": (128, 128, 128, 128),
          "value_hidden": (256, 256, 256, 256, 256),
      }
  )
  return c
