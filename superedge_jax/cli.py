"""Console entry point ``superedge`` (= ``python -m experiments.pipeline``): the main job.

  superedge                                   # cpu_demo preset, report in runs/cpu_demo/report.md
  superedge --config=<presets.py>:gpu --config.collect.num_envs=8192
"""
from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering; must precede importing mujoco


def main(argv=None):
  from absl import app, flags, logging
  from ml_collections import config_flags

  from superedge_jax import presets
  default = f"{presets.__file__}:cpu_demo"
  if "config" not in flags.FLAGS:
    config_flags.DEFINE_config_file("config", default, "pipeline preset file[:preset]", lock_config=True)

  def run(argv_):
    del argv_
    logging.set_verbosity(logging.WARNING)
    from superedge_jax import study
    from superedge_jax.cache import enable_compile_cache
    cfg = flags.FLAGS.config
    enable_compile_cache(cfg.compile_cache)
    study.run_study(cfg)

  app.run(run, argv=argv or sys.argv)


if __name__ == "__main__":
  main()
