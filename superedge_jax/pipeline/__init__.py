"""The main job: the whole study into one run folder.

In: a preset and config overrides. Out: the run folder (config, datasets, checkpoints,
metrics, figures, rollout GIF, ``report.md``): ``study`` runs it, ``presets`` define it,
``report`` and ``render`` write the report and the GIF, ``cli`` is the ``superedge``
command, ``cache`` turns on JAX's persistent compilation cache.
"""
