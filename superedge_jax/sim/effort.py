"""Per-control-step effort of the robot, for the regression targets of the edge dataset.

* ``mechanical_power(data)``: the actuators' absolute mechanical power, sum over the 12 leg
  joints of |joint torque x joint speed|, W (``qfrc_actuator`` and ``qvel`` of the state a
  control step ends in: one sample per control step, the rectangle rule over its substeps).
* ``tracking_error(data, command)``: the planar speed-tracking error |v_cmd - v_base| of the
  base's velocity in its own frame against the commanded (vx, vy), m/s.

The collection integrates both over each sample period (``rollout.Sample.energy`` J,
``Sample.tracking`` mean m/s) and the labelling turns them into each edge's energy per metre
and mean tracking error in its corridor (:func:`superedge_jax.perception.edges.edge_effort`).
"""

from __future__ import annotations

import jax.numpy as jnp

from superedge_jax.sim.rotations import quat_to_mat

N_FREE = 6  # the floating base's velocity dofs come first in qvel


def mechanical_power(data) -> jnp.ndarray:
  """() sum_j |tau_j * qdot_j| over the actuated joints, W."""
  return jnp.sum(jnp.abs(data.qfrc_actuator[N_FREE:] * data.qvel[N_FREE:]))


def tracking_error(data, command) -> jnp.ndarray:
  """() |(vx, vy)_cmd - (vx, vy)_base| with the base velocity in the base frame, m/s."""
  v = quat_to_mat(data.qpos[3:7]).T @ data.qvel[0:3]
  return jnp.linalg.norm(v[:2] - command[:2])
