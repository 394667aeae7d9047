"""Soak run of the collection loop (``superedge_jax.pipeline.soak``): many small chunks,
resident memory after each one.

  python -m experiments.soak_collect --config.chunks=60 --config.out=runs/soak      # CPU, tiny shapes

Writes ``soak.json``: per-chunk wall time and RSS, rollouts done, and the RSS growth per chunk
fitted over the second half of the run (after compilation and the allocator's warm-up).
"""

import json


from experiments.common import define_config, enable_compile_cache, policy_from_flag, print_device, run_app
from superedge_jax.pipeline import soak

_CONFIG = define_config(soak.get_config())


def main(argv):
  del argv
  c = _CONFIG.value
  enable_compile_cache("")  # the default cache folder
  res = soak.soak(c, policy_from_flag(c.policy), print_device())
  print(json.dumps({k: v for k, v in res.items() if k != "per_chunk"}, indent=2))


if __name__ == "__main__":
  run_app(main)
