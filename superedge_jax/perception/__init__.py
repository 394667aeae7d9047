"""Perception: what the robot knows of the terrain.

In: a height field and the base pose. Out: exact lidar ranges and points (``lidar``: the
same hits as ``mujoco.mj_ray``), the point memory that accumulates them (``memory``), and
each edge's G x G height field and point counts binned from the memory (``edges``, which
also defines an edge's corridor over the robot's samples).
"""
