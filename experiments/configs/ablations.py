"""Config of experiments/ablations.py: ``--config=experiments/configs/ablations.py:<preset>``
with preset one of the main job's (cpu_demo default, tiny, gpu, paper); defined in
``superedge_studies/ablations.py`` (``get_config``): ``variants``, ``root``, ``pipeline``
(the preset's main-job config, for every variant) and ``nav`` (navigate's keys; ``nav.envs``
0: no navigation)."""

from superedge_studies.ablations import get_config  # noqa: F401
