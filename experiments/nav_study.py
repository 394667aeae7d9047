"""The navigation confirmation in stages that each fit a short run (train, navigate, pool;
``superedge_studies.nav_study``): naive against SuperEdge on nav_test, pooled over seeds.

  python -m experiments.nav_study --config=experiments/configs/nav_study.py:gpu --config.out=$OUT \
      --config.time_budget_s=540                                   # the first run
  python -m experiments.nav_study --config=experiments/configs/nav_study.py:gpu --config.out=$OUT \
      --config.resume_from=stage --config.time_budget_s=540        # every later run

Each run writes into --config.out (state.tar, study.log, and once pooled, pooled.json and
report.md) after every finished piece; copy that folder to where the next run can read it
(here ``stage/``) and give it as --config.resume_from: the next run, on the same machine or a
fresh one, unpacks it and goes on; one killed mid-piece loses only that piece. The run exits 0
when every stage is done and 3 when its time budget stopped it (run it again to go on).
"""

from experiments.common import define_config, run_app, staged_main
from superedge_studies import nav_study

_CONFIG = define_config("experiments/configs/nav_study.py:cpu")
main = staged_main(_CONFIG, nav_study.StagedRun, "nav_study")


if __name__ == "__main__":
  run_app(main)
