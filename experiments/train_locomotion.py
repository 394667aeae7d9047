"""Train the ANYmal C locomotion policy with Brax PPO (resumes from the workdir's checkpoints).

  python -m experiments.train_locomotion --config.workdir=runs/locomotion
  python -m experiments.train_locomotion --config.num_timesteps=60000000   # continue longer
"""
from absl import app, logging
from ml_collections import config_flags

from superedge_jax.locomotion.training import train_policy

_CONFIG = config_flags.DEFINE_config_file("config", "experiments/configs/locomotion.py", lock_config=True)


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  cfg = _CONFIG.value
  print(train_policy(cfg, cfg.workdir))


if __name__ == "__main__":
  app.run(main)
