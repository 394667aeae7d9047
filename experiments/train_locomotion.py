"""Train the ANYmal C locomotion policy with Brax PPO (resumes from the workdir's checkpoints).

python -m experiments.train_locomotion --config.workdir=runs/locomotion
python -m experiments.train_locomotion --config.num_timesteps=100000000  # continue longer
python -m experiments.train_locomotion --config.time_budget_s=480       # stop cleanly, resume later
"""

from absl import logging
from experiments.common import define_config, enable_compile_cache, run_app
from superedge_jax.sim.locomotion.training import train_policy

_CONFIG = define_config("experiments/configs/locomotion.py")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  cfg = _CONFIG.value
  print("compilation cache:", enable_compile_cache(cfg.compile_cache))
  print(train_policy(cfg, cfg.workdir))


if __name__ == "__main__":
  run_app(main)
