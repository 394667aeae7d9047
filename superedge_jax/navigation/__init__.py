"""Navigation: the trained classifier in the closed loop.

In: a trained classifier and the rollout loop. Out: the classifier as the planner's edge
model (``edge_model``), paired statistics of two planners' outcomes (``stats``: Wilson
intervals, paired bootstrap, McNemar) and their figures (``figures``).
"""
