"""Presets of the main job: ``--config=experiments/configs/pipeline.py:<preset>`` with
preset one of cpu_demo (default), tiny, gpu, paper; defined in superedge_jax/pipeline/presets.py."""

from superedge_jax.pipeline.presets import get_config  # noqa: F401
