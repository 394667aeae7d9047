"""Planning: where to walk.

In: a Halton graph over the terrain square, edge costs or an edge evaluator, the robot's
pose and point memory. Out: A* and LazySP plans (``planner``), pure-pursuit velocity
commands and the stuck rule (``tracker``), and the risk-aware SuperEdge replan with a
classifier as lazy edge evaluator (``risk``).
"""
