"""The GPU-sized results in one resumable campaign (``superedge_studies.campaign``): the
classifier at scale, the navigation confirmation, the speed figures, in that order.

  python -m experiments.gpu_campaign --config=experiments/configs/campaign.py:gpu --config.out=$OUT \
      --config.time_budget_s=540                                    # the first run
  python -m experiments.gpu_campaign --config=experiments/configs/campaign.py:gpu --config.out=$OUT \
      --config.resume_from=stage --config.time_budget_s=540         # every later run
  python -m experiments.gpu_campaign --config=experiments/configs/campaign.py:gpu --config.out=/tmp/c \
      --config.resume_from=stage --config.publish=docs/data/gpu_campaign.json   # the headline file

Each run writes into --config.out (state.tar, campaign.log, results.json, gpu_campaign.json)
after every finished piece; copy that folder to where the next run can read it (here
``stage/``) and give it as --config.resume_from. Exits 0 when every asked piece is done and 3
when the time budget stopped it (run it again to go on).
"""

from experiments.common import define_config, run_app, staged_main
from superedge_studies import campaign

_CONFIG = define_config("experiments/configs/campaign.py:gpu")
main = staged_main(_CONFIG, campaign.Campaign, "gpu_campaign")


if __name__ == "__main__":
  run_app(main)
