"""Collect a SuperEdge edge dataset with the shipped locomotion policy (resumable).

  python -m experiments.collect --config.out=runs/collect/dataset --config.num_chunks=10
  python -m experiments.collect --config.collect.num_envs=2 --config.collect.replans_per_chunk=4 --config.collect.rollout_timeout_s=4 \
      --config.num_chunks=1 --config.out=/tmp/ds                # CPU smoke
Re-running the same command after an interrupt skips the chunks already written.
Several hosts: start the same command on each with ``--config.distributed.num_processes=N
--config.distributed.process_id=i --config.distributed.coordinator=host0:port`` (or
``--config.distributed.auto=True`` where ``jax.distributed.initialize()`` finds the
cluster itself, e.g. SLURM); each process runs its share of the chunks into the shared
``--config.out``, and process 0 writes the summary after all are done.
"""

import json

from absl import logging
import jax

from experiments.common import check_out_folder, define_config, enable_compile_cache, run_app
from experiments.common import init_distributed, policy_from_flag, wait_for_all_processes
from superedge_jax.rollout import collect
from superedge_jax.data import dataset

_CONFIG = define_config("experiments/configs/collect.py")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  cfg = _CONFIG.value
  check_out_folder(cfg.out, "out")
  enable_compile_cache(cfg.compile_cache)
  distributed = init_distributed(cfg.distributed)
  ccfg = collect.config_from_dict(cfg)
  col = collect.make_collector(policy_from_flag(cfg.policy), ccfg)
  collect.collect(col, cfg.out, cfg.num_chunks, cfg.seed)
  if distributed:
    wait_for_all_processes("collect_done", cfg.distributed.barrier_timeout_s)
    if jax.process_index() != 0:
      return
  summary = dataset.summarize(cfg.out)
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  run_app(main)
