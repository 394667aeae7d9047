"""Test-time mirroring and seed ensembles of a finished main-job run's classifiers
(``superedge_jax.classifier.ensembles``): every seed's validation and test AUC without and with
the mirror, and the seeds' mean logit on test with its interval by test rollout.

  python -m experiments.ensembles --config.run=runs/cpu_demo10k_both_ceiling
  python -m experiments.ensembles --config.run=... --config.heights=true   # the ceiling's models

Keys: ``run`` (a finished run folder), ``heights`` (observed, or true: the privileged models
of a ``ceiling=True`` run), ``models`` ("" = the run's), ``out`` ("" = ``<run>/ensembles_<heights>.json``).
"""

from pathlib import Path

import ml_collections
from absl import logging

from experiments.common import define_config, run_app, write_json
from superedge_jax.classifier import ensembles

_CONFIG = define_config(
    ml_collections.ConfigDict({"run": "", "heights": "observed", "models": "", "out": ""})
)


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every restore at INFO
  c = _CONFIG.value
  try:
    res = ensembles.study_of_run(c.run, c.heights, c.models)
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"ensembles: error: {e}") from None
  out = Path(c.out or Path(c.run) / f"ensembles_{c.heights}.json")
  write_json(out, res)
  print("\n".join(ensembles.summary_lines(res) + [f"written {out}"]))


if __name__ == "__main__":
  run_app(main)
