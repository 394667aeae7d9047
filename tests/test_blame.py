"""Blame labels on hand-built rollouts: a failure counts once, for the edge it happened on;
the paper's corridor labels blame every edge near the failure point."""

import pytest
import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.data.batch import FELL, GOAL, STUCK
from superedge_jax.perception import edges as perception_edges
from superedge_jax.rollout import blame as rollout_blame
from superedge_jax.rollout.env import EdgeRecord, RolloutRecord, Sample

PATH = np.array(
    [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [6.0, 0.0]], np.float32
)  # edges A, B, C along +x


def _edges(t_plans, ids=((10, 11, 12),)):
  R, K = len(t_plans), 3
  a = np.broadcast_to(PATH[:K], (R, K, 2)).copy()
  b = np.broadcast_to(PATH[1 : K + 1], (R, K, 2)).copy()
  z = np.zeros((R, K), np.float32)
  eid = np.broadcast_to(np.asarray(ids[0], np.int32), (R, K)).copy()
  return EdgeRecord(
      heights=np.zeros((R, K, 2, 2)),
      counts=np.zeros((R, K, 2, 2)),
      a=a,
      b=b,
      edge_id=eid,
      n_points=z.astype(np.int32),
      distance=z,
      t_plan=np.asarray(t_plans, np.float32)[:, None] + z,
      rid=z.astype(np.int32),
      lookahead=np.broadcast_to(np.arange(K), (R, K)).astype(np.int32),
      valid=np.ones((R, K), bool),
      evaluations=z.astype(np.int32),
      heights_true=np.zeros((R, K, 2, 2)),
  )


def _samples(xy, t, fail_cost):
  n = len(t)
  cost = np.zeros(n, np.float32)
  cost[-1] = fail_cost  # the sample where the rollout ended
  return Sample(
      xy=np.asarray(xy, np.float32),
      cost=cost,
      time=np.asarray(t, np.float32),
      rid=np.zeros(n, np.int32),
      valid=np.ones(n, bool),
      qpos=np.zeros((n, 0)),
      energy=np.zeros(n, np.float32),
      tracking=np.zeros(n, np.float32),
  )


def _rolls(outcome):
  return RolloutRecord(
      outcome=np.array([outcome, GOAL], np.int32),
      component=np.zeros(2, np.int32),
      difficulty=np.zeros(2, np.float32),
      goal_xy=np.zeros((2, 2), np.float32),
      end_time=np.zeros(2, np.float32),
      walked=np.zeros(2, np.float32),
  )


def _walk_past_and_back(fall_x=1.8):
  """Walks from x = 0 past A onto B (x = 3.5 at 6 s), turns back, falls at x = fall_x at 18 s."""
  t = np.concatenate([np.arange(1, 61) * 0.1, 6.0 + np.arange(1, 121) * 0.1])
  x = np.concatenate([np.linspace(0.05, 3.5, 60), np.linspace(3.5, fall_x, 120)])
  return np.stack([x, np.zeros_like(x)], 1), t


def test_a_fall_on_an_edge_walked_past_and_returned_to_blames_only_that_edge():
  xy, t = _walk_past_and_back()
  edges, samples, rolls = _edges([0.0]), _samples(xy, t, 10000.0), _rolls(FELL)
  blame, weight = jax.jit(rollout_blame.blame_labels)(edges, samples, rolls)
  np.testing.assert_array_equal(np.asarray(blame), [[1, 0, 0]])  # A only
  np.testing.assert_array_equal(np.asarray(weight), [[1.0, 1.0, 1.0]])
  # the paper's corridor labels: the fall point at x = 1.8 lies in A's and in B's corridors
  cfg = perception_edges.EdgeConfig(min_samples=1)
  corridor = [
      float(
          perception_edges.edge_traversal_cost(
              samples.xy, samples.cost, samples.time, samples.valid, PATH[k], PATH[k + 1], 0.0, cfg
          ).label
      )
      for k in range(3)
  ]
  assert corridor == [1.0, 1.0, 0.0]


@pytest.mark.slow
def test_every_plan_that_led_there_holds_the_positive_and_the_failure_counts_once():
  xy, t = _walk_past_and_back()
  blame, weight = rollout_blame.blame_labels(
      _edges([0.0, 10.0, 19.0]), _samples(xy, t, 10000.0), _rolls(FELL)
  )
  # the plans at 0 s and 10 s led to the fall at 18 s on A: A positive in both, half a failure
  # each; the plan at 19 s comes after the failure: negatives
  np.testing.assert_array_equal(np.asarray(blame), [[1, 0, 0], [1, 0, 0], [0, 0, 0]])
  np.testing.assert_allclose(np.asarray(weight), [[0.5, 1, 1], [0.5, 1, 1], [1, 1, 1]])
  # the last plan decides which edge: one that routes A's slot elsewhere blames its own edge there
  e = _edges([0.0, 10.0])
  e = e._replace(edge_id=np.array([[10, 11, 12], [20, 11, 12]], np.int32))
  blame, _ = rollout_blame.blame_labels(e, _samples(xy, t, 10000.0), _rolls(FELL))
  np.testing.assert_array_equal(np.asarray(blame), [[0, 0, 0], [1, 0, 0]])


def test_a_stuck_robot_blames_the_edge_ahead_and_a_fall_there_the_edge_under_it():
  x = np.linspace(0.05, 1.9, 40)  # stops 0.1 m before A's end: the obstacle is on B
  xy, t = np.stack([x, np.zeros_like(x)], 1), np.arange(1, 41) * 0.1
  stuck = np.asarray(
      rollout_blame.blame_labels(_edges([0.0]), _samples(xy, t, 10000.0), _rolls(STUCK))[0]
  )
  np.testing.assert_array_equal(stuck, [[0, 1, 0]])
  fell = np.asarray(
      rollout_blame.blame_labels(_edges([0.0]), _samples(xy, t, 10000.0), _rolls(FELL))[0]
  )
  np.testing.assert_array_equal(fell, [[1, 0, 0]])
  # a rollout that reached its goal has no failure: all negatives
  ok = np.asarray(rollout_blame.blame_labels(_edges([0.0]), _samples(xy, t, 0.0), _rolls(GOAL))[0])
  np.testing.assert_array_equal(ok, [[0, 0, 0]])


def test_failure_events_take_each_rollouts_one_failure_sample():
  s = _samples(np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 4.0]]), np.array([0.1, 0.2, 0.3]), 10000.0)
  s = s._replace(
      rid=np.array([0, 0, 1], np.int32), cost=np.array([0.0, 10000.0, 5000.0], np.float32)
  )
  failed, t, xy = rollout_blame.failure_events(s, 3)
  np.testing.assert_array_equal(np.asarray(failed), [True, True, False])
  np.testing.assert_allclose(np.asarray(t)[:2], [0.2, 0.3])
  np.testing.assert_allclose(np.asarray(xy)[:2], [[1.0, 2.0], [3.0, 4.0]])
  assert jnp.isneginf(t[2])
