"""Config of experiments/memory_navigation.py: ``--config=experiments/configs/memory_navigation.py:<preset>``
with preset one of the main job's (cpu_demo default, tiny, gpu, paper); defined in
``superedge_studies/memory_navigation.py`` (``get_config``): ``memories``, ``model``, ``root``,
``pipeline`` (the preset's main job) and ``nav`` (navigate's keys but those each memory sets)."""

from superedge_studies.memory_navigation import get_config  # noqa: F401
