"""The main job: the whole SuperEdge study end to end, with a report.

  python -m experiments.pipeline                                    # cpu_demo (9 min on 2 cores)
  python -m experiments.pipeline --config=experiments/configs/pipeline.py:gpu
  python -m experiments.pipeline --config.run_dir=runs/demo2 --config.collect.num_envs=32
Presets: cpu_demo, tiny, gpu, paper (see superedge_jax/pipeline/presets.py). Same as the `superedge` command.
"""

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

from superedge_jax.pipeline.cli import main  # noqa: E402

if __name__ == "__main__":
  if not any(a.startswith("--config=") or a == "--config" for a in sys.argv[1:]):
    sys.argv.insert(1, "--config=experiments/configs/pipeline.py:cpu_demo")
  sys.exit(main(sys.argv))
