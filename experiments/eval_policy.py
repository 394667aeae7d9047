"""Evaluate a locomotion policy: fall rate and tracking errors per (terrain family x difficulty).

  python -m experiments.eval_policy --config.policy=runs/locomotion/policy.npz --config.out=runs/locomotion/eval.json
  python -m experiments.eval_policy --config.envs_per_cell=4 --config.seconds=4 --config.half_extent=6   # CPU smoke
  python -m experiments.eval_policy --config.distribution=train --config.difficulties=1.0   # train.json's components

Every key: ``superedge_jax.sim.locomotion.evaluation.get_config`` (``EvalConfig``'s defaults).
"""

from absl import logging

from experiments.common import define_config, run_app
from superedge_jax.sim.locomotion import evaluation

_CONFIG = define_config(evaluation.get_config())


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  try:
    evaluation.config_from_dict(_CONFIG.value)  # every value checked before anything is compiled
  except ValueError as e:
    raise SystemExit(f"eval_policy: error: {e}") from None
  evaluation.evaluate_and_write(_CONFIG.value)


if __name__ == "__main__":
  run_app(main)
