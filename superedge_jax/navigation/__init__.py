"""Navigation: the trained classifier in the closed loop.

In: a trained classifier and the rollout loop. Out: the classifier as the planner's edge
model (``edge_model``), the navigation study of the naive planner against SuperEdge planners
on the same terrains, starts and goals (``study``), its per-chunk records and summaries
(``records``), results written as they finish and resumed (``resume``), runs of several
seeds pooled and paired (``pool``), paired statistics (``stats``: Wilson intervals, paired
bootstrap, McNemar) and figures (``figures``).
"""
