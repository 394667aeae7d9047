"""Closed-loop navigation on held-out terrains: the naive planner against SuperEdge (the
trained classifier as lazy edge evaluator), same terrains, starts and goals.

  python -m experiments.navigate --config.classifier=runs/gpu/studies/all/checkpoints/cnn --config.envs=1024
  python -m experiments.navigate --config.classifier=... --config.envs=2 --config.replans=4 --config.policy=zero
  python -m experiments.navigate --config.classifier=... --config.terrain=nav_test --config.risk_weight=4,20
  python -m experiments.navigate --config.classifier=... --config.risk_weight=20 --config.block_threshold=0.5,0.1

Every key of ``experiments/configs/navigate.py`` (``superedge_jax.navigation.study``): a comma
list in risk_weight, block_threshold or hysteresis runs one SuperEdge planner per value (every
combination); ``resume_dir`` keeps each planner's and env chunk's result (a re-run goes on
from there); ``examples_dir`` writes each planner's labelled edges; ``out`` the results JSON
and its figure. Reports per planner: success, fall, stuck and timeout rates, time to goal and
walked length, route statistics, edges judged per replan.
"""

from absl import logging
from experiments.common import define_config, enable_compile_cache, print_device, run_app
from superedge_jax.navigation import study
from superedge_jax.sim.locomotion import policy_by_name

_CONFIG = define_config("experiments/configs/navigate.py")


def main(argv):
  del argv
  c = _CONFIG.value
  study.config_from_dict(c)  # every value checked before anything is compiled (one line: run_app)
  logging.set_verbosity(logging.WARNING)  # orbax's INFO lines on every checkpoint restore
  enable_compile_cache()
  study.run_and_write(
      c, policy_by_name(c.policy), print_device(), log=lambda s: print(s, flush=True)
  )


if __name__ == "__main__":
  run_app(main)
