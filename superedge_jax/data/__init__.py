"""Data: labelled edge examples and their files.

In: per-edge arrays from the rollouts (or a synthetic rule). Out: ``EdgeBatch`` (the
examples' core type, ``batch``), chunked ``.npz`` datasets written atomically, their
loading and summaries, the rollout outcome codes (``dataset``), and a synthetic edge
dataset with a known rule (``synthetic``).
"""
