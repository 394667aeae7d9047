import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from superedge_jax.planning import graph as planning_graph
from superedge_jax.planning import planner
from superedge_jax.planning import tracker

N_NODES = 80


@pytest.fixture(scope="module")
def graph():
  return planning_graph.build_graph(
      5.0, planning_graph.GraphConfig(num_nodes=N_NODES, k=5, goal_band=1.0)
  )


@pytest.fixture(scope="module")
def batched_astar(graph):
  f = lambda s, g, c, w: planner.astar(graph, s, g, c, w, max_path_len=N_NODES)
  return jax.jit(jax.vmap(f, in_axes=(0, 0, 0, None)), static_argnums=3)


def _scipy_dist(graph, cost, start):
  e = np.asarray(graph.edges)
  c = np.asarray(cost, np.float64)
  ok = np.isfinite(c)
  n = graph.num_nodes
  m = csr_matrix((c[ok], (e[ok, 0], e[ok, 1])), shape=(n, n))
  return dijkstra(m, directed=False, indices=start)


def _random_instances(graph, rng, b, related):
  length = np.asarray(graph.edge_length)
  if related:
    cost = length * (1 + rng.uniform(0, 3, (b, graph.num_edges)))
  else:
    cost = rng.uniform(0.0, 1.0, (b, graph.num_edges))
  cost[rng.uniform(size=cost.shape) < 0.35] = np.inf  # blocked edges: some goals unreachable
  starts = rng.integers(0, graph.num_nodes, b)
  goals = rng.integers(0, graph.num_nodes, b)
  e = np.asarray(graph.edges)
  for i in range(0, b, 8):  # wall off some goals completely
    cost[i, (e[:, 0] == goals[i]) | (e[:, 1] == goals[i])] = np.inf
    if goals[i] == starts[i]:
      goals[i] = (goals[i] + 1) % graph.num_nodes
      cost[i, (e[:, 0] == goals[i]) | (e[:, 1] == goals[i])] = np.inf
  return starts.astype(np.int32), goals.astype(np.int32), cost.astype(np.float32)


def test_graph_structure(graph):
  assert graph.nodes.shape == (N_NODES, 2)
  np.testing.assert_allclose(np.asarray(graph.nodes[0]), [0, 0])
  e = np.asarray(graph.edges)
  assert np.all(e[:, 0] < e[:, 1]) and len(np.unique(e, axis=0)) == len(e)
  np.testing.assert_allclose(
      np.asarray(graph.edge_length),
      np.linalg.norm(np.asarray(graph.nodes)[e[:, 0]] - np.asarray(graph.nodes)[e[:, 1]], axis=1),
      rtol=1e-6,
  )
  nb, ne = np.asarray(graph.nbr), np.asarray(graph.nbr_edge)
  for i in range(N_NODES):
    for j, k in zip(nb[i], ne[i]):
      if j >= 0:
        assert set(e[k]) == {i, j}
  border = np.minimum(5 - np.abs(np.asarray(graph.nodes)[np.asarray(graph.goal_nodes)]), 5).min(
      axis=1
  )
  assert np.all(border <= 1.0)
  assert int(planning_graph.nearest_node(graph, jnp.array([0.05, -0.02]))) == 0
  h = planning_graph.halton(5, 2)
  np.testing.assert_allclose(h[:, 0], [0.5, 0.25, 0.75, 0.125, 0.625])
  np.testing.assert_allclose(h[:3, 1], [1 / 3, 2 / 3, 1 / 9])


@pytest.mark.parametrize("related,weight", [(True, 1.0), (False, 0.0)])
def test_astar_matches_scipy_dijkstra(graph, batched_astar, related, weight):
  rng = np.random.default_rng(int(related))
  s, g, c = _random_instances(graph, rng, 64, related)
  plan = batched_astar(jnp.asarray(s), jnp.asarray(g), jnp.asarray(c), weight)
  unreachable = 0
  for i in range(64):
    ref = _scipy_dist(graph, c[i], s[i])[g[i]]
    if np.isinf(ref):
      unreachable += 1
      assert not bool(plan.found[i]) and np.isinf(float(plan.cost[i]))
      continue
    assert bool(plan.found[i])
    assert abs(float(plan.cost[i]) - ref) <= 1e-5 * max(1.0, ref)
    # the returned path is a real path of that cost
    nodes = np.asarray(plan.nodes[i])[: int(plan.num_nodes[i])]
    assert nodes[0] == s[i] and nodes[-1] == g[i]
    eids = np.asarray(plan.edges[i])[: len(nodes) - 1]
    assert np.all(eids >= 0)
    assert abs(c[i][eids].sum() - ref) <= 1e-4 * max(1.0, ref)
  assert 0 < unreachable < 64


def test_vmapped_equals_per_env(graph, batched_astar):
  rng = np.random.default_rng(7)
  s, g, c = _random_instances(graph, rng, 4, True)
  batched = batched_astar(jnp.asarray(s), jnp.asarray(g), jnp.asarray(c), 1.0)
  for i in range(4):
    one = planner.astar(graph, s[i], g[i], jnp.asarray(c[i]), 1.0, max_path_len=N_NODES)
    np.testing.assert_array_equal(np.asarray(one.nodes), np.asarray(batched.nodes[i]))
    assert float(one.cost) == pytest.approx(float(batched.cost[i])) or np.isinf(float(one.cost))


@pytest.mark.parametrize("related", [True, False])
def test_sweep_matches_astar_and_scipy(graph, batched_astar, related):
  """The dense sweep's plans: scipy's shortest-path costs, and A*'s very nodes (the shortest
  path of random float costs is unique), unreachable goals not found."""
  rng = np.random.default_rng(10 + int(related))
  s, g, c = _random_instances(graph, rng, 64, related)
  sweep = jax.jit(
      jax.vmap(lambda s, g, c: planner.sweep_plan(graph, s, g, c, max_path_len=N_NODES))
  )(jnp.asarray(s), jnp.asarray(g), jnp.asarray(c))
  ref = batched_astar(jnp.asarray(s), jnp.asarray(g), jnp.asarray(c), float(related))
  np.testing.assert_array_equal(np.asarray(sweep.found), np.asarray(ref.found))
  np.testing.assert_array_equal(np.asarray(sweep.nodes), np.asarray(ref.nodes))
  np.testing.assert_array_equal(np.asarray(sweep.edges), np.asarray(ref.edges))
  np.testing.assert_array_equal(np.asarray(sweep.num_nodes), np.asarray(ref.num_nodes))
  for i in range(64):
    d = _scipy_dist(graph, c[i], s[i])[g[i]]
    assert np.isinf(d) == (not bool(sweep.found[i]))
    if np.isfinite(d):
      assert abs(float(sweep.cost[i]) - d) <= 1e-5 * max(1.0, d)
  assert 0 < int(np.sum(~np.asarray(sweep.found))) < 64
  # the sweeps stop once nothing changes: about the longest shortest path's hop count
  assert np.asarray(sweep.expanded).max() < N_NODES


def test_sweep_edge_cases(graph):
  length = graph.edge_length
  far = int(np.argmax(np.linalg.norm(np.asarray(graph.nodes), axis=1)))
  assert not bool(planner.sweep_plan(graph, 0, far, length, max_path_len=2).found)
  same = planner.sweep_plan(graph, 3, 3, length, max_path_len=8)  # start is the goal
  assert bool(same.found) and int(same.num_nodes) == 1 and float(same.cost) == 0.0
  assert np.asarray(same.nodes)[0] == 3 and np.all(np.asarray(same.edges) == -1)
  zero = jnp.zeros_like(length)  # zero-cost edges: still a cycle-free path to the goal
  p = planner.sweep_plan(graph, 0, far, zero, max_path_len=N_NODES)
  nodes = np.asarray(p.nodes)[: int(p.num_nodes)]
  assert bool(p.found) and nodes[0] == 0 and nodes[-1] == far and len(set(nodes)) == len(nodes)
  blocked = jnp.full_like(length, jnp.inf)
  assert not bool(planner.sweep_plan(graph, 0, far, blocked, max_path_len=N_NODES).found)
  with pytest.raises(ValueError, match="search"):
    planner.lazy_plan(graph, 0, 1, length, lambda e, m: length[e], max_path_len=8, search="bfs")


def test_path_longer_than_bound_is_not_found(graph):
  far = int(np.argmax(np.linalg.norm(np.asarray(graph.nodes), axis=1)))
  p = planner.astar(graph, 0, far, graph.edge_length, max_path_len=2)
  assert not bool(p.found)


@pytest.mark.parametrize("eval_batch,search", [(None, "astar"), (3, "astar"), (3, "sweep")])
def test_lazy_evaluator_same_cost_fewer_evaluations(graph, eval_batch, search):
  rng = np.random.default_rng(3)
  length = graph.edge_length
  b = 32
  true = np.asarray(length)[None] * (
      1
      + rng.exponential(1.0, (b, graph.num_edges)) * (rng.uniform(size=(b, graph.num_edges)) < 0.4)
  )
  true[rng.uniform(size=true.shape) < 0.1] = np.inf
  true = jnp.asarray(true, jnp.float32)
  starts = jnp.zeros(b, jnp.int32)
  goals = jnp.asarray(rng.choice(np.asarray(graph.goal_nodes), b), jnp.int32)

  def lazy(s, g, tc):
    def evaluate(e, m):
      assert e.shape == m.shape == ((N_NODES - 1,) if eval_batch is None else (eval_batch,))
      return tc[e]

    return planner.lazy_plan(
        graph,
        s,
        g,
        length,
        evaluate,
        max_path_len=N_NODES,
        max_rounds=256,
        eval_batch=eval_batch,
        search=search,
    )

  res = jax.jit(jax.vmap(lazy))(starts, goals, true)
  full = jax.jit(jax.vmap(lambda s, g, tc: planner.astar(graph, s, g, tc, max_path_len=N_NODES)))(
      starts, goals, true
  )
  np.testing.assert_array_equal(np.asarray(res.plan.found), np.asarray(full.found))
  f = np.asarray(full.found)
  np.testing.assert_allclose(np.asarray(res.plan.cost)[f], np.asarray(full.cost)[f], rtol=1e-5)
  ev = np.asarray(res.evaluations)
  assert np.all(ev <= graph.num_edges)
  assert ev.mean() < 0.5 * graph.num_edges, ev.mean()
  # every edge of the final path was evaluated
  for i in np.nonzero(f)[0]:
    pe = np.asarray(res.plan.edges[i])
    assert np.asarray(res.evaluated[i])[pe[pe >= 0]].all()
  assert np.asarray(res.rounds).max() < 256
  with pytest.raises(ValueError, match="eval_batch"):
    planner.lazy_plan(graph, 0, 1, length, lambda e, m: length[e], max_path_len=8, eval_batch=8)


def _drive(path_xy, pose, cfg, dt=0.02, steps=1500):
  path_xy = jnp.asarray(path_xy, jnp.float32)
  valid = jnp.ones(path_xy.shape[0], bool)

  def step(pose, _):
    cmd = tracker.pure_pursuit(pose, path_xy, valid, cfg)
    x, y, th = pose
    new = jnp.array(
        [
            x + dt * cmd.forward * jnp.cos(th),
            y + dt * cmd.forward * jnp.sin(th),
            th + dt * cmd.yaw_rate,
        ]
    )
    return new, (new, cmd.forward, cmd.yaw_rate, cmd.cross_track)

  _, out = jax.jit(lambda p: jax.lax.scan(step, p, None, length=steps))(
      jnp.asarray(pose, jnp.float32)
  )
  return [np.asarray(o) for o in out]


def test_pure_pursuit_straight_line():
  cfg = tracker.TrackerConfig(lookahead=0.6, max_speed=1.0, max_yaw_rate=1.0)
  path = np.stack([np.linspace(0, 10, 11), np.zeros(11)], 1)
  poses, v, wz, xte = _drive(path, [0.0, 0.5, 0.3], cfg, steps=700)
  assert np.all(v <= 1.0 + 1e-6) and np.all(np.abs(wz) <= 1.0 + 1e-6)
  x = poses[:, 0]
  after = x > 3.0
  assert np.abs(poses[after, 1]).max() < 0.02  # converged onto the line
  assert np.abs(poses[-1, :2] - [10, 0]).max() < 0.1  # reached the end and stopped


def test_pure_pursuit_circle():
  cfg = tracker.TrackerConfig(lookahead=0.5, max_speed=0.8, max_yaw_rate=1.0, turn_slowdown=0.5)
  a = np.linspace(0, 1.8 * np.pi, 120)
  path = np.stack([3 * np.cos(a), 3 * np.sin(a)], 1)
  poses, v, wz, xte = _drive(path, [3.0, 0.0, np.pi / 2], cfg, steps=1600)
  r = np.linalg.norm(poses[:, :2], axis=1)
  assert np.abs(r - 3).max() < 0.06  # pure pursuit cuts the corner by ~ L^2 / (2R)
  assert np.linalg.norm(poses[-1, :2] - path[-1]) < 0.15
  assert np.all(np.abs(wz) <= 1.0 + 1e-6)


def test_turn_in_place_and_goal_and_stuck():
  cfg = tracker.TrackerConfig()
  path = jnp.array([[0.0, 0.0], [-3.0, 0.0]])
  cmd = tracker.pure_pursuit(jnp.array([0.0, 0.0, 0.0]), path, jnp.ones(2, bool), cfg)
  assert float(cmd.forward) == 0.0 and abs(float(cmd.yaw_rate)) == pytest.approx(cfg.max_yaw_rate)
  assert bool(tracker.goal_reached(jnp.array([1.0, 1.0]), jnp.array([1.2, 1.1]), 0.5))
  st = tracker.init_stuck(jnp.zeros(2), 0.0)
  st, stuck = tracker.update_stuck(st, jnp.array([0.05, 0.0]), 3.0, 0.2, 5.0)
  assert not bool(stuck)
  st, stuck = tracker.update_stuck(st, jnp.array([0.1, 0.0]), 6.0, 0.2, 5.0)
  assert bool(stuck)
  st, stuck = tracker.update_stuck(st, jnp.array([1.0, 0.0]), 7.0, 0.2, 5.0)
  assert not bool(stuck) and float(st.anchor_time) == 7.0


def test_pure_pursuit_on_a_padded_path_matches_the_unpadded_one():
  """Planner paths are fixed-length with -1 padding; the padding must not pull the path's
  end back to its start (which read as 'arrived' and stopped the robot)."""
  cfg = tracker.TrackerConfig()
  path = jnp.array([[0.0, 0.0], [1.0, 0.5], [2.0, 1.5]])
  padded = jnp.concatenate([path, jnp.full((5, 2), 7.0)])
  valid = jnp.arange(8) < 3
  for pose in ([0.0, 0.0, 0.0], [0.5, -0.2, 1.0], [1.8, 1.2, 0.3]):
    a = tracker.pure_pursuit(jnp.array(pose), path, jnp.ones(3, bool), cfg)
    b = tracker.pure_pursuit(jnp.array(pose), padded, valid, cfg)
    for x, y in zip(a, b):
      np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=1e-5)
    assert float(b.forward) > 0 or abs(float(b.yaw_rate)) > 0
