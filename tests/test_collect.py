"""Data collection: a tiny 2-env collection, labels from real falls, determinism, resume."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.rollout import collect
from superedge_jax.data import batch, dataset
from superedge_jax.planning import graph
from superedge_jax.perception import lidar
from superedge_jax.perception import memory
from superedge_jax.sim import terrain
from superedge_jax.perception.edges import EdgeConfig

DIST = terrain.distribution_from_dict(
    {
        "name": "tiny",
        "size": [4.0, 4.0],
        "cell": 0.1,
        "components": [
            {"family": "flat", "weight": 1.0, "difficulty": [0.0, 0.0]},
            {"family": "bumps", "weight": 1.0, "difficulty": [0.1, 0.2]},
        ],
    }
)
CFG = collect.CollectConfig(
    num_envs=2,
    replans_per_chunk=3,
    control_per_replan=10,
    lidar_every=5,
    sample_every=5,
    lookahead_edges=3,
    rollout_timeout_s=0.4,
    stuck_window_s=0.25,
    max_path_len=24,
    reset_fraction=0.5,
    sensors="lidar",
    lidar=lidar.LidarConfig(azimuth_steps=24, max_range=5.0),
    memory=memory.MemoryConfig(capacity=1024),
    graph=graph.GraphConfig(num_nodes=60, goal_band=1.0),
    edges=EdgeConfig(min_samples=2, stuck_cost=5000.0),
)
FOLD = jnp.array([0, 1, -1, 0, 1, -1, 0, -1, 1, 0, -1, 1], jnp.float32) * 6.0  # belly-flop


def _stand(obs):
  return jnp.zeros(12) * obs[0]


@pytest.fixture(scope="module")
def standing():
  return collect.make_collector(_stand, CFG, DIST)


@pytest.fixture(scope="module")
def standing_data(standing, tmp_path_factory):
  out = tmp_path_factory.mktemp("stand")
  collect.collect(standing, out, 2, seed=3, progress=False, log=lambda *a: None)
  return out


@pytest.mark.slow
def test_records_are_self_consistent(standing, standing_data):
  b = dataset.load_examples(standing_data)
  with np.load(standing_data / "chunk_00000.npz") as z:
    ex = {k: z[k] for k in z.files}
  # a chunk holds the example schema's fields at its dtypes (data.batch), and the outcome counts
  assert list(ex) == [*batch.Example._fields, "rollout_outcomes"]
  assert all(ex[k].dtype == np.dtype(t) or t is np.str_ for k, t in batch.EXAMPLE_DTYPES.items())
  assert ex["family"].dtype.kind == "U"
  assert b.label.size > 0
  np.testing.assert_array_equal(b.label, (b.cost > 0).astype(np.float32))
  # a standing robot never falls; it gets stuck (no progress in the 0.25 s window) before the
  # 0.4 s timeout, and the edges it stands on carry the stuck cost on the one sample where the
  # rollout ended: label 1 exactly for the stuck rollouts
  np.testing.assert_array_equal(ex["label"], (ex["outcome"] == collect.STUCK).astype(np.float32))
  assert (ex["outcome"] == collect.STUCK).any()
  np.testing.assert_allclose(
      (ex["cost"] * ex["n_samples"])[ex["label"] == 1], CFG.edges.stuck_cost, rtol=1e-6
  )
  assert np.all((b.lookahead >= 0) & (b.lookahead < CFG.lookahead_edges))
  assert np.all(ex["n_samples"] >= CFG.edges.min_samples)
  assert np.all(np.isfinite(b.heights)) and np.all(b.distance >= 0)
  np.testing.assert_array_equal(ex["counts"].reshape(len(ex["label"]), -1).sum(1), ex["n_points"])
  # the efforts: finite and >= 0; the regression targets load in place of the failure cost
  assert np.all(np.isfinite(ex["energy"]) & (ex["energy"] >= 0) & (ex["tracking"] >= 0))
  every = [np.load(f) for f in sorted(standing_data.glob("chunk_*.npz"))]
  for target in ("energy", "tracking"):
    np.testing.assert_array_equal(
        dataset.load_labelled(standing_data, "failure", target).cost,
        np.concatenate([z[target] for z in every]),
    )
  nodes = np.asarray(standing.graph.nodes)
  for end in ("edge_a", "edge_b"):  # edge endpoints are graph nodes
    d = np.min(np.linalg.norm(ex[end][:, None] - nodes[None], axis=-1), axis=1)
    assert np.all(d < 1e-5)
  edges = np.asarray(standing.graph.edges)
  ends = {tuple(sorted(e)) for e in edges.tolist()}
  ia = np.argmin(np.linalg.norm(ex["edge_a"][:, None] - nodes[None], axis=-1), 1)
  ib = np.argmin(np.linalg.norm(ex["edge_b"][:, None] - nodes[None], axis=-1), 1)
  assert all(tuple(sorted(p)) in ends for p in zip(ia.tolist(), ib.tolist()))
  # every example's rollout ended inside its chunk (timeout or stuck for a robot standing still)
  assert set(np.unique(ex["outcome"]).tolist()) <= {collect.TIMEOUT, collect.STUCK}
  assert set(np.unique(ex["family"]).tolist()) <= {"flat", "bumps"}
  # the point memory saw the terrain and planned edges hold points (the lidar is blind within
  # ~2.5 m of a robot standing still, so the near, kept edges of this test may hold none)
  edges, _, _, state = standing.run_chunk(jax.random.key(0))
  assert np.all(np.asarray(state.memory.count) > 0)
  assert np.asarray(edges.n_points)[np.asarray(edges.valid)].max() > 0
  assert ex["rollout_outcomes"].sum() >= CFG.num_envs
  # the terrain's own heights of every example (no empty cells), relative to the same reference:
  # where the lidar saw a cell, the mean of its points lies on that surface
  assert ex["heights_true"].shape == ex["heights"].shape and np.all(np.isfinite(ex["heights_true"]))
  seen = np.asarray(edges.counts) > 0
  gap = np.abs(np.asarray(edges.heights, np.float32) - np.asarray(edges.heights_true, np.float32))[
      seen
  ]
  assert seen.sum() > 50 and np.median(gap) < 0.02 and gap.max() < 0.15, (
      seen.sum(),
      np.median(gap),
      gap.max(),
  )
  # blame labels: positives only from failed rollouts, one edge each, each failure weighing 1 in all
  assert set(np.unique(ex["blame"]).tolist()) <= {0, 1}
  pos = ex["blame"] == 1
  assert np.all(ex["outcome"][pos] == collect.STUCK)
  for r in np.unique(ex["rollout"][pos]):
    mine = pos & (ex["rollout"] == r)
    assert len(np.unique(ex["edge_id"][mine])) == 1 and ex["blame_weight"][mine].sum() <= 1 + 1e-5
  np.testing.assert_array_equal(ex["blame_weight"][~pos], 1.0)
  assert dataset.load_labelled(standing_data, "blame").label.size == b.label.size


@pytest.mark.slow
def test_same_seed_same_dataset(standing, standing_data, tmp_path):
  collect.collect(standing, tmp_path, 2, seed=3, progress=False, log=lambda *a: None)
  for name in ("chunk_00000.npz", "chunk_00001.npz"):
    with np.load(standing_data / name) as a, np.load(tmp_path / name) as b:
      assert a.files == b.files
      for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.slow
def test_interrupted_collection_resumes(standing, standing_data, tmp_path):
  collect.collect(standing, tmp_path, 1, seed=3, progress=False, log=lambda *a: None)
  first = (tmp_path / "chunk_00000.npz").stat().st_mtime_ns
  (tmp_path / ".chunk_00001.tmp.npz").write_bytes(b"half-written by a killed run")
  collect.collect(standing, tmp_path, 2, seed=3, progress=False, log=lambda *a: None)
  assert (tmp_path / "chunk_00000.npz").stat().st_mtime_ns == first  # not redone
  assert sorted(p.name for p in tmp_path.glob("chunk_*.npz")) == [
      "chunk_00000.npz",
      "chunk_00001.npz",
  ]
  a, b = dataset.load_examples(standing_data), dataset.load_examples(tmp_path)
  for x, y in zip(a, b):
    np.testing.assert_array_equal(x, y)


def test_missing_chunks_are_this_processs_chunks_not_yet_written(tmp_path):
  assert collect.missing_chunks(tmp_path / "none", 3, 0, 1) == [0, 1, 2]  # no folder yet
  for c in (0, 3):
    np.savez(dataset.chunk_file(tmp_path, c), label=np.zeros(3))
  (tmp_path / ".chunk_00001.tmp.npz").write_bytes(b"half-written")  # not a chunk
  assert collect.missing_chunks(tmp_path, 5, 0, 1) == [1, 2, 4]
  assert collect.missing_chunks(tmp_path, 5, 0, 2) == [2, 4]  # chunks 0, 2, 4 are process 0's
  assert collect.missing_chunks(tmp_path, 5, 1, 2) == [1]  # 1 and 3
  assert collect.missing_chunks(tmp_path, 4, 1, 2) == [1]
  assert collect.missing_chunks(tmp_path, 1, 0, 1) == []
  with pytest.raises(ValueError, match="process_index=2 must be in"):
    collect.missing_chunks(tmp_path, 5, 2, 2)
  # a chunk cut short (its zip directory, written last, missing) or empty is collected again
  whole = dataset.chunk_file(tmp_path, 3).read_bytes()
  dataset.chunk_file(tmp_path, 3).write_bytes(whole[: len(whole) // 2])
  dataset.chunk_file(tmp_path, 4).write_bytes(b"")
  assert collect.missing_chunks(tmp_path, 5, 0, 1) == [1, 2, 3, 4]
  assert collect.readable_chunk(dataset.chunk_file(tmp_path, 0))
  assert not collect.readable_chunk(tmp_path / "absent.npz")


@pytest.mark.slow
def test_a_second_collector_of_the_same_settings_reuses_the_compiled_chunk(
    standing, standing_data, tmp_path
):
  # the same policy, config and terrains: the traced program of the module's collector (no
  # new trace, no compile), and the same dataset
  again = collect.make_collector(_stand, CFG, DIST)
  assert again.run_chunk_with is standing.run_chunk_with and again.label is standing.label
  before = standing.run_chunk_with._cache_size()
  collect.collect(again, tmp_path, 1, seed=3, progress=False, log=lambda *a: None)
  assert standing.run_chunk_with._cache_size() == before
  with np.load(standing_data / "chunk_00000.npz") as a, np.load(tmp_path / "chunk_00000.npz") as b:
    for k in a.files:
      np.testing.assert_array_equal(a[k], b[k])
  # other settings, or a policy that is another function, get a program of their own
  other = collect.make_collector(_stand, dataclasses.replace(CFG, rollout_timeout_s=0.3), DIST)
  assert other.run_chunk_with is not standing.run_chunk_with
  assert collect.make_collector(lambda o: _stand(o), CFG, DIST).run_chunk_with is not (
      standing.run_chunk_with
  )


@pytest.mark.slow
def test_a_collector_compiled_ahead_gives_the_same_chunks(standing, standing_data, tmp_path):
  # its program traced and compiled in the background thread (here read back from the
  # suite's compile cache), then run by the chunks: the same files bit for bit
  ahead = collect.compile_ahead(standing)
  assert standing.compiling is None and ahead.compiling is not None
  lines = []
  collect.collect(ahead, tmp_path, 2, seed=3, progress=False, log=lines.append)
  assert ahead.compiling.done() and ahead.compiling.exception() is None
  assert not any("compiling the collection program" in line for line in lines)
  # asked again (a collector of the same settings made again): the same compile, not a new one
  assert collect.compile_ahead(collect.make_collector(_stand, CFG, DIST)).compiling is (
      ahead.compiling
  )
  for name in ("chunk_00000.npz", "chunk_00001.npz"):
    with np.load(standing_data / name) as a, np.load(tmp_path / name) as b:
      assert a.files == b.files
      for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])


def _collapse_or_blow_up(obs):
  """Envs whose tracker asks for a left turn get a NaN action (a numerical blow-up), the
  others fold their legs and fall."""
  return jnp.where(obs[-1] > 0, jnp.nan, FOLD)


@pytest.mark.slow
def test_real_falls_are_labelled_and_blown_up_rollouts_are_discarded():
  col = collect.make_collector(
      _collapse_or_blow_up,
      dataclasses.replace(CFG, num_envs=4, rollout_timeout_s=0.6, stuck_window_s=6.0),
      DIST,
  )
  edges, samples, rolls, state = col.run_chunk(jax.random.key(1))
  lab = col.label(edges, samples, rolls)
  ex = collect.chunk_examples(col, edges, lab, rolls, 0)
  counts = collect.rollout_counts(rolls, edges)
  assert counts["nonfinite"] > 0 and counts["fell"] > 0
  assert np.all(
      np.isfinite(np.asarray(state.data.qpos))
  )  # blown-up envs hold their last finite state
  assert ex.label.size > 0
  assert np.all(ex.outcome == collect.FELL)  # no example comes from a non-finite rollout
  out = np.asarray(rolls.outcome)
  n_r = CFG.replans_per_chunk + 1
  bad = {e * n_r + r for e, r in zip(*np.nonzero(out == collect.NONFINITE))}
  assert not bad & set(ex.rollout.tolist())
  # the edge the robot stood on when it collapsed carries the fall cost
  first = ex.lookahead == 0
  assert first.any() and np.all(ex.label[first] == 1.0)
  assert np.all(ex.cost[ex.label == 1] > 0)
  np.testing.assert_allclose(
      (ex.cost * ex.n_samples)[ex.label == 1], CFG.edges.fall_cost, rtol=1e-6
  )

  # each edge's energy per metre and mean tracking error, from the samples, in NumPy
  def fl(x):  # (envs, replans, K, ...) -> (envs, replans * K, ...), as the labels
    x = np.asarray(x)
    return x.reshape(x.shape[0], -1, *x.shape[3:])

  A, B, TP, RID = fl(edges.a), fl(edges.b), fl(edges.t_plan), fl(edges.rid)
  sx, st = np.asarray(samples.xy), np.asarray(samples.time)
  sv = np.asarray(samples.valid)
  se, sk = np.asarray(samples.energy), np.asarray(samples.tracking)
  le, lt = np.asarray(lab.energy), np.asarray(lab.tracking)
  checked = 0
  for e in range(A.shape[0]):
    for i in range(A.shape[1]):
      a, b = A[e, i], B[e, i]
      u = np.clip(np.sum((sx[e] - a) * (b - a), -1) / np.sum((b - a) ** 2), 0, 1)
      dist = np.linalg.norm(a + u[:, None] * (b - a) - sx[e], axis=-1)
      use = (
          sv[e]
          & (np.asarray(samples.rid)[e] == RID[e, i])
          & (dist <= CFG.edges.corridor_width)
          & (st[e] > TP[e, i])
      )
      if use.any():
        np.testing.assert_allclose(le[e, i], se[e][use].sum() / np.linalg.norm(b - a), rtol=1e-4)
        np.testing.assert_allclose(lt[e, i], sk[e][use].mean(), rtol=1e-4)
        checked += 1
  assert checked > 0 and np.all(se[~sv] == 0)  # ended envs spend nothing
  # one fall sample per fallen rollout, none after it; the rollout cut by the chunk end is dropped
  s_cost, s_rid, s_ok = np.asarray(samples.cost), np.asarray(samples.rid), np.asarray(samples.valid)
  assert np.all(np.isin(out[:, 0], (collect.FELL, collect.NONFINITE)))
  for e in range(out.shape[0]):
    for r in np.unique(s_rid[e][s_ok[e]]):
      m = s_ok[e] & (s_rid[e] == r)
      assert (s_cost[e][m] > 0).sum() == (1 if out[e, r] == collect.FELL else 0)


@pytest.mark.slow
def test_ended_env_resets_and_pooled_scans_equal_every_env_drawing_and_per_env_scans(standing):
  # CFG draws terrains only for the envs whose rollout ended, one env a block (2 envs: up to
  # two blocks a replan), and casts both envs' rays together (the default pooled caster);
  # reset_fraction=0 (the default) draws for every env and keeps the draws of the ended ones,
  # and the tiered caster scans each env on its own: the same chunk
  assert CFG.lidar.method == "pooled"
  every = collect.make_collector(
      _stand,
      dataclasses.replace(
          CFG, reset_fraction=0.0, lidar=dataclasses.replace(CFG.lidar, method="tiered")
      ),
      DIST,
  )
  key = jax.random.key(5)
  a, b = standing.run_chunk(key), every.run_chunk(key)
  # every env's first rollout ended and the next one started (both at one replan: two blocks)
  assert np.all(np.asarray(a[2].outcome)[:, 0] != collect.RUNNING) and np.all(
      np.asarray(a[3].rid) >= 1
  )
  data = lambda x: jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x
  for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
    x, y = np.asarray(data(x)), np.asarray(data(y))
    if np.issubdtype(x.dtype, np.floating):
      np.testing.assert_allclose(x.astype(np.float64), y.astype(np.float64), rtol=1e-5, atol=1e-5)
    else:
      np.testing.assert_array_equal(x, y)


def test_config_errors_name_the_key():
  with pytest.raises(ValueError, match="reset_fraction"):
    collect.CollectConfig(reset_fraction=1.5).validate()
  with pytest.raises(ValueError, match="lidar_every"):
    collect.CollectConfig(control_per_replan=50, lidar_every=20).validate()
  with pytest.raises(ValueError, match="num_envs"):
    collect.CollectConfig(num_envs=0).validate()
  with pytest.raises(ValueError, match="half_side"):
    collect.config_from_dict({"collect": {}, "edges": {"half_side": -1.0}}).validate()
  with pytest.raises(ValueError, match="collect.bogus"):
    collect.config_from_dict({"collect": {"bogus": 1}})
  # a rollout allowed to run longer than a chunk could never end inside one (and be labelled)
  with pytest.raises(ValueError, match=r"rollout_timeout_s=5.0 exceeds the chunk's 0.6 s"):
    collect.make_collector(_stand, dataclasses.replace(CFG, rollout_timeout_s=5.0), DIST)
