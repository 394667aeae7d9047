"""Evaluate a locomotion policy: fall rate and tracking errors per (terrain family x difficulty).

  python -m experiments.eval_policy --policy=runs/locomotion/policy.npz --out=runs/locomotion/eval.json
  python -m experiments.eval_policy --envs_per_cell=4 --seconds=4 --half_extent=6   # CPU smoke
  python -m experiments.eval_policy --distribution=train --difficulties=1.0   # train.json's components
"""
import json

from absl import app, flags, logging

from experiments.common import run_app

from superedge_jax.sim import terrain as T
from superedge_jax.sim.locomotion import load_policy
from superedge_jax.sim.locomotion.evaluation import EvalConfig, distribution_components, evaluate_policy

flags.DEFINE_string("policy", None, "policy .npz (default: the shipped policy)")
flags.DEFINE_string("out", None, "write the table as JSON here")
flags.DEFINE_integer("envs_per_cell", 128, "episodes per (family, difficulty)")
flags.DEFINE_float("seconds", 20.0, "episode length")
flags.DEFINE_float("half_extent", 25.0, "terrain half extent (m)")
flags.DEFINE_string("families", ",".join(EvalConfig.families), "comma-separated families")
flags.DEFINE_string("params", "{}", 'JSON {family: {param: value}} over the family defaults, e.g. \'{"bumps": {"max_height": 0.7}}\'')
flags.DEFINE_string("difficulties", "0.1,0.3,0.6,1.0", "comma-separated difficulties")
flags.DEFINE_string("distribution", None, "evaluate this terrain distribution's components (each with its "
                    "params and name; e.g. train) and their weighted mean, instead of --families/--params")
flags.DEFINE_integer("seed", 0, "PRNG seed of the terrains, commands and start headings")
FLAGS = flags.FLAGS


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  try:
    params = json.loads(FLAGS.params)
  except json.JSONDecodeError as e:
    raise app.UsageError(f"--params is not JSON ({e}): {FLAGS.params!r}")
  comps = None
  if FLAGS.distribution:
    if params or FLAGS["families"].present:
      raise app.UsageError("--distribution takes its components' families and params; drop --families / --params")
    comps = distribution_components(T.load_distribution(FLAGS.distribution))
  policy, meta = load_policy(FLAGS.policy)
  cfg = EvalConfig(families=tuple(FLAGS.families.split(",")), components=comps,
                   difficulties=tuple(float(x) for x in FLAGS.difficulties.split(",")),
                   envs_per_cell=FLAGS.envs_per_cell, family_params=params, seconds=FLAGS.seconds, half_extent=FLAGS.half_extent,
                   seed=FLAGS.seed)
  rows = evaluate_policy(policy, cfg)
  if FLAGS.out:
    with open(FLAGS.out, "w") as f:
      json.dump({"policy": meta, "params": params, "distribution": FLAGS.distribution, "rows": rows}, f, indent=2)


if __name__ == "__main__":
  run_app(main)
