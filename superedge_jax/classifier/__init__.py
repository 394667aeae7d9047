"""The edge classifier: models, training, metrics and evaluation.

In: ``EdgeBatch`` datasets. Out: trained classifiers as orbax checkpoints and jittable
``predict`` functions (``train``), the paper's CNN and its ablations (``models``),
ROC / PR / AUC / AP in JAX (``metrics``), grouped evaluation and baselines
(``evaluation``), figures (``figures``) and the train-and-evaluate study (``study``).
"""
