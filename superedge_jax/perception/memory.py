"""PointMemory: a fixed-capacity, per-env buffer of world-frame lidar points.

Two insertion policies, both jittable and vmappable (one memory per env under ``vmap``):

- ``"ring"`` (the paper's): every valid new point is written at the head; when the buffer
  is full the oldest points are overwritten first.
- ``"voxel"`` (the paper's proposed improvement): a point whose voxel (cubes of side
  ``voxel_size``) already holds a point in memory, or holds an earlier point of the same
  scan, is not added, so the same capacity covers more of the world. Occupied voxels are
  kept in a direct-mapped hash table of ``table_factor * capacity`` slots; when two
  different voxels map to the same slot the later one takes it, so an evicted voxel may
  later receive a second point (rare: a few % of voxels at the default load). When the
  buffer is full, new points overwrite the oldest ones, as in the ring, and their voxels
  are released.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

POLICIES = ("ring", "voxel")
_EMPTY = -1  # a Python constant: no device array (and no backend start) at import


@dataclasses.dataclass(frozen=True)
class MemoryConfig:
  """Point memory capacity and policy: ring (newest points) or voxel (one point per voxel)."""

  capacity: int = 20000  # points the memory holds
  policy: str = "ring"  # "ring": the newest points; "voxel": one point per voxel, newest kept
  voxel_size: float = 0.1  # voxel side of the voxel policy, m
  table_factor: int = 4  # the voxel policy's hash table holds this many slots per point

  def validate(self):
    if self.policy not in POLICIES:
      raise ValueError(f"memory policy must be one of {POLICIES}, got {self.policy!r}")
    if int(self.capacity) < 1:
      raise ValueError(f"memory capacity must be >= 1, got {self.capacity}")
    if not self.voxel_size > 0:
      raise ValueError(f"memory voxel_size must be > 0, got {self.voxel_size}")
    if int(self.table_factor) < 1:
      raise ValueError(f"memory table_factor must be >= 1, got {self.table_factor}")
    return self


@struct.dataclass
class PointMemory:
  """A fixed-capacity point memory (a pytree): points, validity, write head and the voxel table."""

  points: jax.Array  # (C, 3) float32
  valid: jax.Array  # (C,) bool
  head: jax.Array  # () int32: next slot to write
  count: jax.Array  # () int32: number of valid points
  voxel: jax.Array  # (C,) int32 voxel key of each slot (-1: none)
  table: jax.Array  # (T,) int32 hash table of occupied voxel keys (-1: empty); T = 1 for ring


def init_memory(cfg: MemoryConfig) -> PointMemory:
  c = int(cfg.capacity)
  t = c * int(cfg.table_factor) if cfg.policy == "voxel" else 1
  return PointMemory(
      points=jnp.zeros((c, 3), jnp.float32),
      valid=jnp.zeros((c,), bool),
      head=jnp.int32(0),
      count=jnp.int32(0),
      voxel=jnp.full((c,), -1, jnp.int32),
      table=jnp.full((t,), -1, jnp.int32),
  )


def voxel_keys(points, voxel_size):
  """Non-negative int32 keys of the voxels holding ``points`` (N, 3); 21/21/... bit packing."""
  ijk = jnp.floor(points / voxel_size).astype(jnp.int32)
  ijk = jnp.clip(ijk + jnp.array([1024, 1024, 256]), 0, jnp.array([2047, 2047, 511]))
  return (ijk[:, 0] << 20 | ijk[:, 1] << 9 | ijk[:, 2]).astype(jnp.int32) & 0x7FFFFFFF


def _hash(keys, size):
  h = (keys.astype(jnp.uint32) * jnp.uint32(2654435761)) ^ (keys.astype(jnp.uint32) >> 15)
  return (h % jnp.uint32(size)).astype(jnp.int32)


def _write(mem: PointMemory, points, keep, keys):
  """Writes the ``keep`` points in order at the head, wrapping (the last C win)."""
  cap = mem.points.shape[0]
  n_new = jnp.sum(keep).astype(jnp.int32)
  rank = jnp.cumsum(keep) - 1
  keep = keep & (rank >= n_new - cap)  # more new points than capacity: keep the newest C
  slot = jnp.where(keep, (mem.head + rank) % cap, cap)  # cap = out of range -> dropped
  old_voxel = mem.voxel
  points_out = mem.points.at[slot].set(points, mode="drop")
  valid_out = mem.valid.at[slot].set(True, mode="drop")
  voxel_out = mem.voxel.at[slot].set(keys, mode="drop")
  written = jnp.zeros((cap,), bool).at[slot].set(True, mode="drop")
  table = mem.table
  if table.shape[0] > 1:
    # release the voxels of overwritten slots (if the table still maps them), then claim new ones
    evicted = written & mem.valid & (old_voxel >= 0)
    hs = _hash(old_voxel, table.shape[0])
    release = evicted & (table[hs] == old_voxel)
    table = table.at[jnp.where(release, hs, table.shape[0])].set(_EMPTY, mode="drop")
    hn = _hash(keys, table.shape[0])
    table = table.at[jnp.where(keep, hn, table.shape[0])].set(keys, mode="drop")
  count = jnp.minimum(mem.count + n_new, cap)
  head = (mem.head + jnp.minimum(n_new, cap)) % cap
  return PointMemory(
      points_out, valid_out, head.astype(jnp.int32), count.astype(jnp.int32), voxel_out, table
  )


def insert(mem: PointMemory, points, valid, cfg: MemoryConfig) -> PointMemory:
  """Adds the ``valid`` rows of ``points`` (N, 3) under ``cfg.policy``. Pure; vmappable."""
  points = jnp.asarray(points, jnp.float32)
  valid = jnp.asarray(valid, bool)
  if cfg.policy == "ring":
    return _write(mem, points, valid, jnp.full(valid.shape, -1, jnp.int32))
  keys = voxel_keys(points, cfg.voxel_size)
  n = keys.shape[0]
  # first point of each voxel within this scan (sort keys; invalid points sort last)
  skey = jnp.where(valid, keys, jnp.int32(0x7FFFFFFF))
  order = jnp.argsort(skey, stable=True)
  sk = skey[order]
  first_sorted = jnp.concatenate([jnp.array([True]), sk[1:] != sk[:-1]])
  first = jnp.zeros((n,), bool).at[order].set(first_sorted)
  # voxels already in memory
  seen = mem.table[_hash(keys, mem.table.shape[0])] == keys
  keep = valid & first & ~seen
  return _write(mem, points, keep, keys)


def unique_voxels(mem: PointMemory, voxel_size) -> jax.Array:
  """Number of distinct voxels covered by the valid points in memory (for diagnostics)."""
  k = jnp.where(mem.valid, voxel_keys(mem.points, voxel_size), jnp.int32(0x7FFFFFFF))
  s = jnp.sort(k)
  new = jnp.concatenate([jnp.array([True]), s[1:] != s[:-1]]) & (s != 0x7FFFFFFF)
  return jnp.sum(new)
