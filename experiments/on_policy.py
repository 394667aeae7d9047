"""On-policy data rounds (``superedge_studies.on_policy``): the SuperEdge planner walks
the training terrain with the current classifier, which is trained again on the union of the
run's data and the planner's own labelled edges, then navigates against the naive planner.

  python -m experiments.on_policy --config=experiments/configs/on_policy.py:cpu --config.run=runs/cpu_demo

writes <run>/on_policy (or --config.out): round_<r>/ and rounds.json / rounds.md. Steps on
disk are not run again (the same command resumes).
"""

from experiments.common import config_main, define_config, run_app
from superedge_studies import on_policy

_CONFIG = define_config("experiments/configs/on_policy.py:cpu")
main = config_main(_CONFIG, "on_policy", on_policy.run, on_policy.table)

if __name__ == "__main__":
  run_app(main)
