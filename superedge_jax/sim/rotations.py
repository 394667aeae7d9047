"""Small rotation helpers shared by the scene-level stages (locomotion, lidar, collection)."""

import jax.numpy as jnp


def quat_to_mat(q):
  """Rotation matrix of a unit quaternion (w, x, y, z)."""
  w, x, y, z = q[0], q[1], q[2], q[3]
  return jnp.array(
      [
          [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
          [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
          [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
      ]
  )
