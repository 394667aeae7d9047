"""Rollouts: the paper's Algorithm 1 for thousands of robots at once.

In: a locomotion policy, a planner, a terrain distribution and a ``CollectConfig``.
Out: per chunk, the edge, sample and rollout records of every env and their labels;
datasets of labelled edges on disk (``collect``). ``env`` holds the rollout env (static data,
reset and the steps), ``loop`` the nested scans over its steps and the labelling.
"""
