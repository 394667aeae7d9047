"""SuperEdge data collection (the paper's Algorithm 1) for many ANYmal C robots at once.

In: a locomotion policy, a :class:`CollectConfig` and a terrain distribution. Out: chunked
datasets of labelled edges (``chunk_NNNNN.npz``, see ``superedge_jax.data.dataset``).

One *chunk* is one jitted call (:func:`make_collector`'s ``run_chunk``, the loop of
``superedge_jax.rollout.loop`` over the steps of ``superedge_jax.rollout.env.RolloutEnv``): every
env starts a fresh rollout, then runs rollouts back to back for ``replans_per_chunk`` replan
periods; a rollout that ends mid-period keeps its env frozen until the next replan period,
where the env resets. Labels come after the chunk (``label``): each recorded edge's
traversal cost is the mean sample cost in its corridor after its plan time, within the same
rollout (:func:`superedge_jax.perception.edges.edge_traversal_cost`). Edges are kept when the rollout
ended inside the chunk (rollouts cut by the chunk's end are dropped, so that no edge is
called safe only because time ran out), the rollout's state stayed finite, and the edge
holds at least ``min_samples`` samples. :func:`collect` runs and writes chunks with resume;
chunks are independent (own keys from the seed and the chunk index), so a resumed
collection equals an uninterrupted one.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import queue
import sys
import threading
from typing import Callable, NamedTuple, Optional

import jax
import numpy as np

from superedge_jax.core.files import write_json
from superedge_jax.planning import graph as planning_graph
from superedge_jax.data import batch
from superedge_jax.rollout import env as rollout_env
from superedge_jax.rollout import loop
from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain as sim_terrain

# the collection's config (its own module, read by the rollout env too)
from superedge_jax.rollout.config import SECTIONS, SENSORS, CollectConfig, config_from_dict  # noqa: F401

# rollout outcomes (the codes of the dataset's ``outcome`` field)
from superedge_jax.data.batch import FELL, GOAL, NO_ROUTE, NONFINITE, OUTCOMES, RUNNING, STUCK, TIMEOUT  # noqa: E402,F401


class Collector(NamedTuple):
  """A collection program: its config, scene, graph and terrains, the jitted chunk and label
  functions, and the rollout env whose steps they scan (for profiling its stages alone)."""

  cfg: CollectConfig
  scene: sim_scene.Scene
  graph: planning_graph.Graph
  dist: sim_terrain.TerrainDistribution
  # (key) -> (edges, samples, rollouts, final state), with the env's planner_params
  run_chunk: Callable
  label: Callable  # (edges, samples, rollouts) -> data.batch.EdgeLabels of every planned edge
  env: rollout_env.RolloutEnv
  run_chunk_with: Callable  # (key, planner_params) -> the same: one compiled program for every params of a shape
  # with compile_ahead: the compile of ``run_chunk``'s program, running in the background
  compiling: Optional[concurrent.futures.Future] = None


def replan_period_s(cfg: CollectConfig, scene_cfg: sim_scene.SceneConfig = None) -> float:
  """Seconds between replans: ``cfg.control_per_replan`` control steps."""
  return cfg.control_per_replan * rollout_env.control_dt(scene_cfg)


def env_sharding(num_envs: int, devices=None):
  """Envs split evenly over the local devices along a one-axis mesh ``("envs",)``. Local
  only: with several processes (``jax.distributed``) each runs its own chunks, see
  :func:`collect`."""
  devices = list(devices or jax.local_devices())
  if num_envs % len(devices):
    raise ValueError(
        f"collect.num_envs={num_envs} must be a multiple of the number of devices "
        f"({len(devices)}): each device runs the same number of envs"
    )
  mesh = jax.sharding.Mesh(np.array(devices), ("envs",))
  return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("envs"))


def make_collector(
    policy: Callable,
    cfg: CollectConfig = CollectConfig(),
    dist: sim_terrain.TerrainDistribution = None,
    scene_cfg: sim_scene.SceneConfig = None,
    planner: rollout_env.Planner = rollout_env.naive_planner,
    planner_params=None,
) -> Collector:
  """The jitted chunk and label functions for ``policy(obs (45,)) -> action (12,)`` on
  terrains from ``dist`` (default: the distribution named ``cfg.terrain``), planning with
  ``planner`` (default the naive length-optimal one; SuperEdge's lazy planner is
  ``superedge_jax.planning.risk.superedge_planner``) and its data ``planner_params`` (a
  classifier's weights: an argument of the compiled chunk, see ``Collector.run_chunk_with``)."""
  dist = dist if dist is not None else sim_terrain.load_distribution(cfg.terrain)
  scene_cfg = scene_cfg or sim_scene.scene_config_for(dist)
  cfg.validate(scene_cfg.cell)
  chunk_s = cfg.replans_per_chunk * replan_period_s(cfg, scene_cfg)
  if cfg.rollout_timeout_s > chunk_s + 1e-6:
    # rollouts cut by the chunk's end are dropped, so one that may run longer than a chunk
    # could never be labelled: the timeout would never fire and long rollouts would be lost
    raise ValueError(
        f"collect.rollout_timeout_s={cfg.rollout_timeout_s} exceeds the chunk's {chunk_s:g} s "
        f"(collect.replans_per_chunk={cfg.replans_per_chunk} x control_per_replan="
        f"{cfg.control_per_replan} x {rollout_env.control_dt(scene_cfg):g} s)"
    )
  env, run_chunk_with, label = _program(policy, cfg, dist, scene_cfg, planner)
  env = dataclasses.replace(env, planner_params=planner_params)
  return Collector(
      cfg,
      env.scene,
      env.graph,
      dist,
      lambda key: run_chunk_with(key, planner_params),
      label,
      env,
      run_chunk_with,
  )


# the jitted programs of this process's last few settings: a collector of the same policy,
# config, terrains, scene and planner (the main job run again from a notebook, an on-policy
# round, a resumed campaign) reuses the traced and compiled chunk instead of tracing it again
_PROGRAMS: dict = {}
_KEPT_PROGRAMS = 4


def _program(policy, cfg, dist, scene_cfg, planner):
  """(rollout env without planner data, jitted ``run_chunk_with``, jitted ``label``) of these
  settings, built once per process (settings that cannot be hashed are built every time)."""
  key = (policy, cfg, dist, scene_cfg, planner)
  try:
    hash(key)
  except TypeError:
    key = None
  if key is not None and key in _PROGRAMS:
    return _PROGRAMS[key]
  env = rollout_env.RolloutEnv.create(policy, cfg, dist, scene_cfg, planner, None)
  block = int(math.ceil(cfg.reset_fraction * cfg.num_envs)) if cfg.reset_fraction > 0 else 0
  shard = env_sharding(cfg.num_envs)
  run_chunk_with = jax.jit(
      lambda key, params: loop.run_chunk(
          dataclasses.replace(env, planner_params=params), key, block, shard
      )
  )
  label = jax.jit(lambda edges, samples, rolls: loop.label_chunk(cfg.edges, edges, samples, rolls))
  if key is not None:
    while len(_PROGRAMS) >= _KEPT_PROGRAMS:
      _PROGRAMS.pop(next(iter(_PROGRAMS)))
    _PROGRAMS[key] = (env, run_chunk_with, label)
  return env, run_chunk_with, label


_COMPILES = None  # the background compile thread's queue of (future, compile), made on first use
# (program, planner params' shapes) -> its compile job: a collector made again in this process
# (the main job resumed, another test of the same settings) reuses it instead of tracing again
_AHEAD: dict = {}


def _compile_worker(jobs):
  while True:
    job, fn = jobs.get()
    if job.set_running_or_notify_cancel():
      try:
        job.set_result(fn())
      except BaseException as e:  # handed to whoever waits on the job
        job.set_exception(e)


def compile_ahead(col: Collector) -> Collector:
  """The same collector, its chunk program traced and compiled in a background thread (XLA's
  compile releases the GIL, so it overlaps the run of another program: the test terrains'
  program while the training chunks run); its ``run_chunk`` waits for that compile, then runs
  the compiled program: the same chunk as without. The thread compiles one program at a time,
  in the order asked, and is a daemon: an interrupted run does not wait for it. The same
  program asked again in this process reuses its compile; one in the compile cache costs a
  trace and a cache read."""
  global _COMPILES
  if _COMPILES is None:
    _COMPILES = queue.SimpleQueue()
    threading.Thread(
        target=_compile_worker, args=(_COMPILES,), name="superedge-compile", daemon=True
    ).start()
  params = col.env.planner_params
  leaves, tree = jax.tree.flatten(params)
  key = (
      col.run_chunk_with,
      tree,
      tuple((np.shape(x), str(getattr(x, "dtype", ""))) for x in leaves),
  )
  job = _AHEAD.get(key)
  if job is None or (job.done() and job.exception() is not None):
    job = concurrent.futures.Future()
    # a chunk key is jax.random.fold_in of a jax.random.key: a typed scalar key like this one
    _COMPILES.put((job, lambda: col.run_chunk_with.lower(jax.random.key(0), params).compile()))
    while len(_AHEAD) >= _KEPT_PROGRAMS:
      _AHEAD.pop(next(iter(_AHEAD)))
    _AHEAD[key] = job
  return col._replace(run_chunk=lambda k: job.result()(k, params), compiling=job)


def compile_state(col: Collector) -> str:
  """Where ``col``'s chunk program stands before its next run: "waiting" (its background
  compile, :func:`compile_ahead`, still running), "to compile" (the next call compiles it) or
  "compiled"."""
  if col.compiling is not None:
    return "compiled" if col.compiling.done() else "waiting"
  return "compiled" if col.run_chunk_with._cache_size() else "to compile"


def _first_keys(chunk_key, num_envs: int) -> jax.Array:
  """(envs, 4) keys of every env's rollout 0 in the chunk run with ``chunk_key``: terrain, yaw,
  goal, next (keep in step with run_chunk and fresh)."""
  return jax.vmap(lambda k: jax.random.split(k, 4))(jax.random.split(chunk_key, num_envs))


def first_terrain_keys(chunk_key, num_envs: int) -> jax.Array:
  """The keys ``T.sample_terrain`` draws rollout 0's terrain of every env from, in the chunk
  run with ``chunk_key``."""
  return _first_keys(chunk_key, num_envs)[:, 0]


def first_terrain(col: Collector, chunk_key, env: int) -> sim_terrain.HeightField:
  """The terrain of rollout 0 of ``env`` in the chunk run with ``chunk_key`` (for rendering)."""
  return sim_terrain.sample_terrain(
      first_terrain_keys(chunk_key, col.cfg.num_envs)[env], col.dist
  ).heightfield


def first_goal(col: Collector, chunk_key, env: int) -> jax.Array:
  """The goal (x, y) of rollout 0 of ``env`` in the chunk run with ``chunk_key``."""
  return col.graph.nodes[
      planning_graph.sample_goal(_first_keys(chunk_key, col.cfg.num_envs)[env, 2], col.graph)
  ]


def chunk_examples(
    col: Collector,
    edges: rollout_env.EdgeRecord,
    lab: dict,
    rolls: rollout_env.RolloutRecord,
    chunk: int,
) -> batch.Example:
  """The kept examples of one chunk (the dataset's fields, ``data.batch.Example``)."""
  g = col.cfg.edges.grid
  flat = {
      k: np.asarray(v).reshape((col.cfg.num_envs, -1) + np.asarray(v).shape[3:])
      for k, v in edges._asdict().items()
      if v is not None
  }
  lab = batch.EdgeLabels(*[np.asarray(v) for v in lab])
  keep = lab.keep
  env_idx = np.broadcast_to(np.arange(col.cfg.num_envs)[:, None], keep.shape)
  n_r = col.cfg.replans_per_chunk + 1
  rid = flat["rid"][keep]
  fields = {
      **{k: flat[k][keep] for k in ("lookahead", "distance", "n_points", "edge_id", "t_plan")},
      **{k: flat[k][keep].reshape(-1, g, g) for k in ("heights", "counts", "heights_true")},
      **{k: v[keep] for k, v in lab._asdict().items() if k != "keep"},
      "family": np.asarray(col.dist.family_names)[lab.component[keep]],
      "rollout": (chunk * col.cfg.num_envs + env_idx[keep]).astype(np.int64) * n_r + rid,
      "edge_a": flat["a"][keep],
      "edge_b": flat["b"][keep],
  }
  return batch.as_example(fields)


def save_labelled(
    col: Collector,
    out_dir,
    chunk: int,
    edges: rollout_env.EdgeRecord,
    samples,
    rolls: rollout_env.RolloutRecord,
    lab=None,
):
  """Labels one chunk's edges (unless given their labels ``lab``) and writes its kept examples
  (with the chunk's rollout outcome counts) atomically as ``out_dir/chunk_<chunk>.npz``;
  returns (its EdgeBatch, the counts)."""
  from superedge_jax.data import dataset

  lab = col.label(edges, samples, rolls) if lab is None else lab
  ex = chunk_examples(col, edges, lab, rolls, chunk)
  counts = rollout_counts(rolls, edges)
  rest = {k: v for k, v in ex._asdict().items() if k not in batch.EdgeBatch._fields}
  edge_batch = batch.edge_batch(ex)
  dataset.save_chunk(
      out_dir, chunk, edge_batch, **rest, rollout_outcomes=np.array([counts[n] for n in OUTCOMES])
  )
  return edge_batch, counts


def rollout_counts(rolls: rollout_env.RolloutRecord, edges: rollout_env.EdgeRecord) -> dict:
  """Outcome counts of the rollouts of one chunk (rollout slots never started are skipped:
  ``edges`` tells which were, since every started rollout planned at least once)."""
  out = np.asarray(rolls.outcome)
  used = np.zeros(out.shape, bool)
  rid = np.asarray(edges.rid).reshape(out.shape[0], -1)
  used[np.arange(out.shape[0])[:, None], rid] = True
  return {name: int(((out == code) & used).sum()) for code, name in enumerate(OUTCOMES)}


def resident_mb():
  """This process's resident memory now (MB, from /proc/self/statm), None where unavailable."""
  try:
    import os

    with open("/proc/self/statm") as f:
      return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
  except (OSError, ValueError, IndexError):
    return None


def _my_chunks(num_chunks: int, process_index, process_count):
  """This process's index and count (JAX's unless given) and the chunks it runs."""
  pi = jax.process_index() if process_index is None else int(process_index)
  pc = jax.process_count() if process_count is None else int(process_count)
  if not 0 <= pi < pc:
    raise ValueError(f"collect process_index={pi} must be in [0, process_count={pc})")
  mine = [c for c in range(int(num_chunks)) if c % pc == pi]
  return pi, pc, mine


def missing_chunks(out_dir, num_chunks: int, process_index=None, process_count=None) -> list:
  """The chunks of this process (as :func:`collect` splits them) not yet in ``out_dir``, or
  there but unreadable (:func:`readable_chunk`: a truncated or corrupt file, to collect again)."""
  from pathlib import Path

  from superedge_jax.data import dataset

  _, _, mine = _my_chunks(num_chunks, process_index, process_count)
  return [c for c in mine if not readable_chunk(dataset.chunk_file(Path(out_dir), c))]


def readable_chunk(path) -> bool:
  """A chunk file that exists and opens as an ``.npz`` (its zip directory, written last, is
  whole): chunks are written atomically, so one that fails came from elsewhere (a cut copy)."""
  import zipfile

  try:
    with zipfile.ZipFile(path) as z:
      return bool(z.namelist())
  except (OSError, zipfile.BadZipFile):
    return False


def chunk_key(seed: int, c: int) -> jax.Array:
  """The key chunk ``c`` of a :func:`collect` with ``seed`` runs with."""
  return jax.random.fold_in(jax.random.key(int(seed)), int(c))


def _run_chunk(col: "Collector", out_dir, seed: int, c: int, on_chunk=None) -> dict:
  """Runs, labels and writes chunk ``c`` (and hands it to ``on_chunk``); its line of the run
  log."""
  import time

  t0 = time.perf_counter()
  key = chunk_key(seed, c)
  edges, samples, rolls, _ = col.run_chunk(key)
  lab = col.label(edges, samples, rolls)
  examples, counts = save_labelled(col, out_dir, c, edges, samples, rolls, lab)
  if on_chunk is not None:
    on_chunk(c, key, edges, samples, lab)
  dt = time.perf_counter() - t0
  return {
      "chunk": c,
      "examples": int(examples.label.size),
      "positives": int(examples.label.sum()),
      "wall_s": dt,
      "rollouts": counts,
      "rss_mb": resident_mb(),
  }


def _log_compile_state(col, todo, log):
  """Says, before the first chunk, whether the collection program still has to compile."""
  state = compile_state(col) if todo else "compiled"
  if state == "waiting":
    log(
        f"collect: waiting for the compile of the collection program for {col.cfg.num_envs} envs "
        f"(started before; minutes on a CPU, a later run reads it from the compile cache)"
    )
  elif state == "to compile":
    log(
        f"collect: compiling the collection program for {col.cfg.num_envs} envs before the first chunk "
        f"(minutes on a CPU; a later run with the same settings reads it from the compile cache)"
    )


def _progress_line(chunk, stats, todo: int) -> str:
  """The line a collection logs after each chunk where no progress bar is drawn."""
  st, done = stats[-1], len(stats)
  left = (todo - done) * sum(x["wall_s"] for x in stats) / done
  return (
      f"collect: chunk {chunk} written ({done} of {todo}): {st['examples']} examples, "
      f"{st['positives']} positive, {st['wall_s']:.0f} s; about {left / 60:.1f} min left"
  )


def collect(
    col: Collector,
    out_dir,
    num_chunks: int,
    seed: int = 0,
    progress: bool = True,
    log=print,
    process_index: int = None,
    process_count: int = None,
    on_chunk=None,
) -> dict:
  """Runs chunks ``0 .. num_chunks-1`` into ``out_dir`` (one ``chunk_NNNNN.npz`` each, written
  atomically), skipping chunks already there: a re-run after an interrupt resumes. Each chunk
  run is also handed to ``on_chunk(chunk, key, edges, samples, labels)`` when given (the main
  job's GIF takes its robots' joint traces from chunk 0).

  Several processes (hosts, after ``jax.distributed.initialize``; by default
  ``jax.process_index()`` of ``jax.process_count()``) share one ``out_dir``: process ``i``
  runs the chunks ``c`` with ``c % count == i`` on its local devices. Chunk keys depend on
  the seed and the chunk index only, so the dataset is the same for any number of
  processes and devices. Process ``i > 0`` writes its run log as ``collect.<i>.json``."""
  import json
  from pathlib import Path

  from superedge_jax.data import dataset

  if int(num_chunks) < 1:
    raise ValueError(f"collect num_chunks must be >= 1, got {num_chunks}")
  out_dir = Path(out_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  pi, pc, mine = _my_chunks(num_chunks, process_index, process_count)
  todo = missing_chunks(out_dir, num_chunks, pi, pc)
  for c in todo:
    f = dataset.chunk_file(out_dir, c)
    if f.exists():
      log(f"collect: {f} is unreadable (truncated or corrupt); collecting chunk {c} again")
  log(
      f"collect: {len(mine) - len(todo)} of this process's {len(mine)} chunks (of {num_chunks}) already in {out_dir}"
  )
  bar = None
  if progress and sys.stderr.isatty():  # a bar on a terminal; plain lines in a log file
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc="collect chunks", unit="chunk")
  stats = []
  # each chunk's wall time (run, labels and write; a run's first chunk includes the compile), kept
  # across resumed runs, outside the chunks so that the same seed gives the same files
  times_file = out_dir / ("chunk_times.json" if pi == 0 else f"chunk_times.{pi}.json")
  chunk_times = json.loads(times_file.read_text()) if times_file.exists() else {}
  _log_compile_state(col, todo, log)
  for c in todo:
    st = _run_chunk(col, out_dir, seed, c, on_chunk)
    stats.append(st)
    chunk_times[str(c)] = st["wall_s"]
    # after every chunk: a killed run keeps its chunks' times
    write_json(times_file, chunk_times)
    if bar is not None:
      bar.update(1)
      bar.set_postfix(examples=st["examples"], pos=st["positives"])
    elif progress:
      log(_progress_line(c, stats, len(todo)))
  if bar is not None:
    bar.close()
  meta = {
      "num_chunks": int(num_chunks),
      "seed": int(seed),
      "terrain": col.dist.name,
      "families": list(col.dist.family_names),
      "outcomes": list(OUTCOMES),
      "config": dataclasses.asdict(col.cfg),
      "process": [pi, pc],
      "this_run": stats,
  }
  name = "collect.json" if pi == 0 else f"collect.{pi}.json"
  write_json(out_dir / name, meta, default=str)
  return meta


def chunk_seconds(out_dir) -> float:
  """The wall time the chunks now in ``out_dir`` took to collect, by whichever run (or
  process) wrote them (``chunk_times*.json``); chunks without a recorded time count 0."""
  import json
  from pathlib import Path

  from superedge_jax.data import dataset

  out_dir = Path(out_dir)
  present = {
      str(int(p.stem[len("chunk_") :])) for p in dataset.chunk_paths(out_dir)
  }  # chunk_00012 -> "12"
  times = {}
  for f in sorted(out_dir.glob("chunk_times*.json")):
    times.update(json.loads(f.read_text()))
  return float(sum(v for k, v in times.items() if k in present))
