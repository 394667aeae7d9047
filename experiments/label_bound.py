"""The label-noise bound (``superedge_studies.label_bound``): plans on the test terrain
replayed several times each; the Bayes bound of any classifier's AUC beside the run's
observed and privileged classifiers on the same edges.

  python -m experiments.label_bound --config=experiments/configs/label_bound.py:cpu \
      --config.run=runs/abl/base --config.privileged_run=runs/abl/privileged

writes into <run>/bound (or --config.out) and adds the bound's table to the run's report.md;
a main job run with --config.ceiling=True needs no privileged_run (its own ceiling models are
scored). Rounds already on disk are not run again (the same command resumes).
"""

import json

from experiments.common import config_main, define_config, run_app
from superedge_studies import label_bound

_CONFIG = define_config("experiments/configs/label_bound.py:cpu")
main = config_main(
    _CONFIG,
    "label_bound",
    label_bound.run,
    lambda res: json.dumps({k: v for k, v in res.items() if k != "config"}, indent=1),
)

if __name__ == "__main__":
  run_app(main)
