"""Navigation with another point memory, as a step list (``superedge_studies.memory_navigation``):
per memory policy a main job collected with it, then naive against SuperEdge with its classifier
under the same memory, then the memories side by side (``<root>/compare/compare.json``).

  python -m experiments.memory_navigation --config.root=runs/memory_nav                 # CPU, cpu_demo
  python -m experiments.memory_navigation --config=experiments/configs/memory_navigation.py:gpu \
    --config.pipeline.collect.num_envs=2048 --config.nav.envs=1024 --config.root=OUT

Each step is a folder under ``root`` (``step.json`` holds its settings' key): a re-run skips the
finished steps, goes on inside a cut one, and refuses a step whose settings changed, naming them.
"""

from experiments.common import config_main, define_config, run_app
from superedge_studies import memory_navigation

_CONFIG = define_config("experiments/configs/memory_navigation.py")
main = config_main(_CONFIG, "memory_navigation", memory_navigation.run, lambda r: r["compare"])

if __name__ == "__main__":
  run_app(main)
