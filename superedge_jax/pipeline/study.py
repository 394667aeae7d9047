"""The main job: collection with the locomotion policy, the datasets, the edge classifiers and
their ablations trained and evaluated, a video and a report, in one run folder.

``run_study(config)`` (config from :mod:`superedge_jax.pipeline.presets`) writes under
``config.run_dir``::

  config.json              the resolved config
  dataset/train, test      chunked edge datasets (collection resumes from finished chunks)
  dataset_summary.json     counts and positive fractions (overall, by family, by look-ahead)
  studies/<name>/          per study: train/test subsets, classifier checkpoints, metrics.json, figures/
  rollouts.gif             a few robots of a collection chunk (skipped with a note without OpenGL)
  metrics.json             every study's AUC/AP table, timings, hardware
  report.md                the report
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import time
from pathlib import Path

import jax
import ml_collections
import numpy as np

from superedge_jax.core import sections
from superedge_jax.core.files import write_json
from superedge_jax.rollout import collect
from superedge_jax.data import dataset
from superedge_jax.pipeline import presets
from superedge_jax.sim import terrain
from superedge_jax.data.batch import EdgeBatch


def parse_studies(spec: str):
  """``"796:400,all"`` -> [("796x400", 796, 400), ("all", None, None)]."""
  out = []
  for part in [p.strip() for p in str(spec).split(",") if p.strip()]:
    if part == "all":
      out.append(("all", None, None))
      continue
    try:
      n_tr, n_te = (int(x) for x in part.split(":"))
    except ValueError:
      raise ValueError(f"config.studies: {part!r} is neither 'all' nor 'N_TRAIN:N_TEST'") from None
    if n_tr < 1 or n_te < 1:
      raise ValueError(f"config.studies: sizes must be >= 1, got {part!r}")
    out.append((f"{n_tr}x{n_te}", n_tr, n_te))
  if not out:
    raise ValueError("config.studies is empty")
  return out


def classifier_config(c, train_path, test_path, workdir) -> ml_collections.ConfigDict:
  cc = ml_collections.ConfigDict()
  cc.workdir = str(workdir)
  cc.data = ml_collections.ConfigDict(
      {
          "source": "dataset",
          "train_path": str(train_path),
          "test_path": str(test_path),
          "n_train": 1,
          "n_test": 1,
          "grid": int(c.edges.grid),
          "max_lookahead": 4,
          "seed": int(c.seed),
      }
  )
  cc.models = c.models
  cc.train = ml_collections.ConfigDict(c.train.to_dict())
  cc.spec = ml_collections.ConfigDict(c.spec.to_dict())
  # the collection settings the examples were made under: saved in each checkpoint, and the
  # shipped classifier is scored where they are its own
  from superedge_jax.classifier import study as classifier_study

  for k, sec in classifier_study.collection_settings(c).get("collection", {}).items():
    cc[k] = ml_collections.ConfigDict(sec)
  return cc


def validate(c):
  """Checks every value at start; errors name the config key."""
  if c.preset not in presets.PRESETS:
    raise ValueError(f"config.preset: unknown preset {c.preset!r}; known: {presets.PRESETS}")
  if Path(c.run_dir).exists() and not Path(c.run_dir).is_dir():
    raise ValueError(
        f"config.run_dir {c.run_dir!r} is a file: name a folder (new, or a run to resume)"
    )
  for name in ("train_chunks", "test_chunks"):
    if int(c[name]) < 1:
      raise ValueError(f"config.{name} must be >= 1, got {c[name]}")
  dist = terrain.load_distribution(c.collect.terrain)
  test_dist = terrain.load_distribution(c.test_terrain)
  if tuple(test_dist.size) != tuple(dist.size) or test_dist.cell != dist.cell:
    raise ValueError(
        f"config.test_terrain {c.test_terrain!r} has another size/cell than {c.collect.terrain!r}"
    )
  ccfg = collect.config_from_dict(c).validate(dist.cell)
  parse_studies(c.studies)
  if not isinstance(c.ceiling, bool):
    raise ValueError(f"config.ceiling must be True or False, got {c.ceiling!r}")
  if c.ceiling and c.train.heights != "observed":
    raise ValueError(
        f"config.ceiling=True compares the observed heights with the terrain's own; it needs "
        f"train.heights='observed', got {c.train.heights!r}"
    )
  if c.train.augment == "mirror" and c.edges.frame != "edge":
    raise ValueError(
        f"config.train.augment='mirror' mirrors each patch across the edge axis, a symmetry of "
        f"edge-aligned patches only: it needs config.edges.frame='edge', got {c.edges.frame!r} (for "
        f"world-aligned patches use train.augment='dihedral' or 'none')"
    )
  from superedge_jax.classifier import study as classifier_study

  classifier_study.validate_config(
      classifier_config(c, "-", "-", "-")
  )  # models and training sections; no data paths yet
  if c.video.enabled:
    if not ccfg.trace:
      raise ValueError(
          "config.video.enabled=True draws training chunk 0's robots from their recorded joint "
          "traces: it needs config.collect.trace=True (the main job's default), got False; or "
          "set config.video.enabled=False"
      )
    if not 1 <= int(c.video.robots) <= ccfg.num_envs:
      raise ValueError(
          f"config.video.robots must be 1 .. config.collect.num_envs ({ccfg.num_envs}): the GIF "
          f"shows training chunk 0's first robots; got {c.video.robots}"
      )
    if not float(c.video.seconds) > 0:
      raise ValueError(f"config.video.seconds must be > 0, got {c.video.seconds}")
  return ccfg


# the config keys a run's dataset depends on: a run folder holding chunks resumes under the same
DATA_KEYS = (
    "collect",
    "lidar",
    "cameras",
    "memory",
    "edges",
    "graph",
    "tracker",
    "fall",
    "seed",
    "policy",
    "test_terrain",
)

# keys of DATA_KEYS' sections that change no example: the joint traces are an extra output beside
# the examples (cpu_demo's training chunk 0 with and without them: its 23 arrays bit for bit)
SAME_DATA = ("collect.trace", "collect.route_records")
# keys added after runs were collected without them: missing there and at this value now is no
# change (the data were collected as this value collects them)
ADDED_KEYS = {"collect.end_without_route": False}


def config_changes(old, new, keys=None) -> list:
  """``[(dotted key, old value, new value)]`` where two configs (dicts or ConfigDicts, compared
  as JSON) differ, over the top-level ``keys`` (default: all); a key on one side only counts,
  with ``None`` for the missing value."""

  a, b = (
      json.loads(json.dumps(x.to_dict() if hasattr(x, "to_dict") else x, default=str))
      for x in (old, new)
  )
  top = lambda k: k.split(".", 1)[0]
  return [c for c in sections.flat_changes(a, b) if keys is None or top(c[0]) in keys]


class StudyError(ValueError):
  """A condition of the run's data or folder that the user must change (the ``superedge``
  command reports it in one line): a resume under other settings, a one-class dataset."""


def check_resume(c, run: Path):
  """Raises when ``run`` holds dataset chunks collected under other settings (``DATA_KEYS`` of
  its ``config.json``) than ``c``'s, naming each changed key: resuming would mix two datasets."""
  f = run / "config.json"
  splits = [run / "dataset" / s for s in ("train", "test")]
  if not f.exists() or not any(d.exists() and dataset.chunk_paths(d) for d in splits):
    return
  changes = [
      (k, o, n)
      for k, o, n in config_changes(json.loads(f.read_text()), c, DATA_KEYS)
      if k not in SAME_DATA and not (o is None and k in ADDED_KEYS and n == ADDED_KEYS[k])
  ]
  if changes:
    said = "; ".join(f"{k}: {o!r} there, {n!r} now" for k, o, n in changes)
    raise StudyError(
        f"{run / 'dataset'} was collected under other settings ({said}); resuming would mix two "
        f"datasets: use another run_dir, or delete that dataset"
    )


def _study_data(run: Path, name: str, split: str, n) -> Path:
  """The data folder of split ``split`` of study ``name``: the run's dataset when the study
  takes all of it (``n`` None), else the study's own one-chunk subset."""
  return run / "dataset" / split if n is None else run / "studies" / name / split


def _subset(run: Path, name: str, split: str, n, key) -> Path:
  """Writes (for n not None) a random subset of n examples of the run's ``split`` dataset (all
  when larger) as one chunk in the study's folder; returns the study's data folder."""
  out = _study_data(run, name, split, n)
  if n is None:
    return out
  _, parts = dataset.load_chunks(run / "dataset" / split)
  keys = [
      k
      for k in parts[0]
      if all(k in p and np.ndim(p[k]) >= 1 and len(p[k]) == len(p["label"]) for p in parts)
  ]
  data = {k: np.concatenate([p[k] for p in parts]) for k in keys}
  total = len(data["label"])
  idx = np.sort(np.asarray(jax.random.permutation(key, total))[: min(n, total)])
  sub = {k: v[idx] for k, v in data.items()}
  batch = EdgeBatch(*[sub.pop(k) for k in EdgeBatch._fields])
  for old in out.glob("chunk_*.npz"):
    old.unlink()
  dataset.save_chunk(out, 0, batch, **sub)
  return out


def _hardware():
  dev = jax.devices()[0]
  import os
  import platform

  return {
      "platform": dev.platform,
      "device": getattr(dev, "device_kind", str(dev)),
      "devices": jax.device_count(),
      "jax": jax.__version__,
      "cpu_count": os.cpu_count(),
      "host": platform.node(),
  }


def _dataset_summary(run: Path) -> dict:
  """Counts of the run's two datasets (``dataset_summary.json``); refuses a one-class dataset."""
  summary = {k: dataset.summarize(run / "dataset" / k, collect.OUTCOMES) for k in ("train", "test")}
  summary["rollouts"] = {s: _rollouts(run / "dataset" / s) for s in ("train", "test")}
  write_json(run / "dataset_summary.json", summary)
  for s in ("train", "test"):
    lab = dataset.load_examples(run / "dataset" / s).label
    if lab.size == 0 or lab.min() == lab.max():
      raise StudyError(
          f"the {s} dataset in {run / 'dataset' / s} holds {lab.size} examples of a single class; "
          f"collect more (config.{s}_chunks, config.collect.num_envs) or harder terrain"
      )
  return summary


def _run_studies(c, run: Path, timings: dict, log) -> dict:
  """Trains and evaluates the classifiers of every study in ``c.studies`` (and, with
  ``c.ceiling``, the same on the terrain's own heights); adds each study's time to ``timings``."""
  from superedge_jax.classifier import study as classifier_study

  results = {}
  for i, (name, n_tr, n_te) in enumerate(parse_studies(c.studies)):
    t0 = time.perf_counter()
    sd = run / "studies" / name
    k_tr, k_te = jax.random.split(jax.random.key(int(c.seed) + 100 + i))
    tr = _subset(run, name, "train", n_tr, k_tr)
    te = _subset(run, name, "test", n_te, k_te)
    cc = classifier_config(c, tr, te, sd)
    train_out = classifier_study.train_classifiers(cc, sd, log=log)
    results[name] = classifier_study.evaluate_classifiers(cc, sd, log=log)
    results[name]["train"] = {
        k: {
            "examples_per_s": v["examples_per_s"],
            "train_time_s": v["train_time_s"],
            "num_params": v["num_params"],
        }
        for k, v in train_out.items()
    }
    if c.ceiling:  # the same models, edges and labels on the terrain's own heights
      pc = classifier_config(c, tr, te, sd / "privileged")
      pc.train.heights = "true"
      classifier_study.train_classifiers(pc, sd / "privileged", log=log)
      results[name]["privileged"] = classifier_study.evaluate_classifiers(
          pc, sd / "privileged", log=log
      )
    timings[f"study_{name}_s"] = time.perf_counter() - t0
  return results


def run_study(c, policy=None, log=print) -> dict:
  """Runs the whole study for config ``c``; ``policy`` (a jittable ``obs -> action``)
  defaults to the one ``c.policy`` names (a file, a stand-in, or "" the shipped one)."""
  t_all = time.perf_counter()
  ccfg = validate(c)
  run = Path(c.run_dir)
  check_resume(c, run)
  run.mkdir(parents=True, exist_ok=True)
  write_json(run / "config.json", c.to_dict(), default=str)
  timings = {}
  if policy is None:
    from superedge_jax.sim.locomotion import policy_by_name

    policy = policy_by_name(c.policy)

  t0 = time.perf_counter()
  vnote = _video_note(c, log)  # None: a GIF is made
  first = {}  # training chunk 0's first robots, when this run collects that chunk
  col = collect_datasets(
      c, ccfg, run, policy, log, _keep_first(first, int(c.video.robots)) if vnote is None else None
  )
  timings["collection_s"] = time.perf_counter() - t0
  # a resumed run loads the chunks an earlier one wrote: their own wall times, summed, say
  # what the whole collection cost (a chunk's run and labels; the first chunk of each run
  # includes the compile)
  timings["collection_chunks_s"] = sum(
      collect.chunk_seconds(run / "dataset" / s) for s in ("train", "test")
  )
  summary = _dataset_summary(run)

  from superedge_jax.classifier import study as classifier_study

  gif = _start_video(c, None if vnote is not None else col, first, run, log, timings)
  results = _run_studies(c, run, timings, log)
  video = vnote if vnote is not None else gif()
  timings["total_s"] = time.perf_counter() - t_all
  cc = classifier_config(c, "-", "-", "-")
  metrics = {
      "preset": c.preset,
      "hardware": _hardware(),
      "timings": timings,
      "dataset": summary,
      "label": classifier_study.label_of(cc),
      "target": classifier_study.target_of(cc) if c.train.loss == "mse" else None,
      "studies": results,
      "video": video,
  }
  write_json(run / "metrics.json", metrics, default=str)
  from superedge_jax.pipeline import report

  path = report.write_report(run, metrics)
  best = max(
      (
          (s, m, v["auc"])
          for s, r in results.items()
          for m, v in r["models"].items()
          if not m.startswith("shipped_")
      ),
      key=lambda x: x[2],
  )
  log(
      f"superedge: report at {path} ({summary['train']['examples']} train / {summary['test']['examples']} test "
      f"examples; best AUC {best[2]:.3f} by {best[1]} in study {best[0]}; {timings['total_s']:.0f} s)"
  )
  return metrics


def collect_datasets(c, ccfg, run: Path, policy, log=print, on_chunk=None):
  """The run's training and test datasets (``run/dataset/{train,test}``), chunk by chunk from
  the chunks already there: the same chunks wherever they are collected (the keys come from
  ``c.seed``). With ``c.compile_ahead`` the programs still needed compile in the background
  (``collect.compile_ahead``): the training terrains', then the test terrains' while the
  training chunks run. ``on_chunk`` hears every training chunk this run collects
  (``collect.collect``). Returns the training collector."""
  col_train = collect.make_collector(policy, ccfg)
  # on the training terrains this is the training collector's program (make_collector keeps it)
  col_test = collect.make_collector(policy, dataclasses.replace(ccfg, terrain=c.test_terrain))
  # one compile at a time, in this order, in the background: the training program's (the
  # first chunk waits for it), then the test terrains' while the chunks run (on 2 cores a
  # compile running beside another compile gains nothing: each uses both)
  ahead = bool(c.get("compile_ahead", True))
  if ahead and collect.missing_chunks(run / "dataset" / "train", c.train_chunks):
    col_train = collect.compile_ahead(col_train)
  if (
      ahead
      and collect.missing_chunks(run / "dataset" / "test", c.test_chunks)
      and col_test.run_chunk_with is not col_train.run_chunk_with
  ):
    col_test = collect.compile_ahead(col_test)
  collect.collect(
      col_train,
      run / "dataset" / "train",
      int(c.train_chunks),
      int(c.seed),
      log=log,
      on_chunk=on_chunk,
  )
  collect.collect(col_test, run / "dataset" / "test", int(c.test_chunks), int(c.seed) + 1, log=log)
  return col_train


def _rollouts(folder: Path) -> dict:
  tot = np.zeros(len(collect.OUTCOMES), np.int64)
  for f in dataset.chunk_paths(folder):
    with np.load(f) as z:
      if "rollout_outcomes" in z.files:
        tot += z["rollout_outcomes"]
  return {n: int(v) for n, v in zip(collect.OUTCOMES, tot)}


def _video_note(c, log):
  """None where the run makes its GIF; else the video entry saying why not."""
  if not c.video.enabled:
    return {"path": None, "note": "disabled (config.video.enabled=False)"}
  from superedge_jax.pipeline import render

  try:
    render.check_available(int(c.video.width), int(c.video.height))  # before the collection
  except render.RenderUnavailable as e:
    log(f"video skipped: {e}")
    return {"path": None, "note": f"skipped: {e}"}
  return None


def _keep_first(first: dict, robots: int):
  """``collect.collect``'s ``on_chunk`` that keeps chunk 0's key and its first ``robots`` envs'
  edges, samples (with the joint traces) and labels in ``first["chunk"]``, on the host."""

  def keep(chunk, key, edges, samples, lab):
    if chunk == 0:
      head = jax.tree.map(lambda x: np.asarray(x[:robots]), (edges, samples, lab))
      first["chunk"] = (key, *head)

  return keep


def _start_video(c, col, first: dict, run: Path, log, timings: dict):
  """Starts the GIF (:func:`_video`): with ``c.video.background`` in a thread, beside the
  classifiers' training (whose small steps leave the CPU's cores part-idle), else when its
  result is asked for; returns the function that gives that result. The GIF's own wall time
  goes into ``timings["video_s"]``."""

  def timed():
    t0 = time.perf_counter()
    try:
      return _video(c, col, first, run, log)
    finally:
      timings["video_s"] = time.perf_counter() - t0

  if col is None:
    timings["video_s"] = 0.0
    return lambda: None
  if not c.video.get("background", True):
    return timed
  pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="gif")
  future = pool.submit(timed)
  pool.shutdown(wait=False)
  return future.result


def _video(c, col, first: dict, run: Path, log) -> dict:
  """Renders the first ``c.video.robots`` robots of training chunk 0 (collector ``col``, run
  with joint traces), their first ``c.video.seconds``: from ``first["chunk"]``
  (:func:`_keep_first`) where this run collected that chunk, else running the chunk again
  (a resumed run; the same chunk, so the same GIF)."""
  from superedge_jax.pipeline import render

  n = int(c.video.robots)
  made = run / "rollouts.gif.json"  # the settings the GIF there was drawn under
  settings = json.loads(json.dumps(c.video.to_dict()))
  if "chunk" not in first and (run / "rollouts.gif").exists() and made.exists():
    if json.loads(made.read_text()) == settings:
      log(
          "video: rollouts.gif is there from an earlier run with the same settings; not drawn again"
      )
      return {"path": "rollouts.gif", "note": "from an earlier run of this folder"}
  try:
    if "chunk" in first:
      key, edges, samples, lab = first["chunk"]
    else:
      doing = {
          "waiting": "waiting for the compile of",
          "to compile": "compiling and running",
          "compiled": "running",
      }[collect.compile_state(col)]
      log(
          f"video: {doing} training chunk 0 again for the joint traces of its first {n} robots "
          f"(the chunk's file is from an earlier run)"
      )
      key = collect.chunk_key(int(c.seed), 0)
      edges, samples, rolls, _ = col.run_chunk(key)
      lab = col.label(edges, samples, rolls)
    path = render.render_rollouts(
        col,
        key,
        edges,
        samples,
        lab,
        run / "rollouts.gif",
        robots=n,
        width=int(c.video.width),
        height=int(c.video.height),
        fps=int(c.video.fps),
        log=log,
        seconds=float(c.video.seconds),
    )
    write_json(made, settings)
    return {
        "path": path.name,
        "note": f"MUJOCO_GL={__import__('os').environ.get('MUJOCO_GL', '(unset)')}",
    }
  except render.RenderUnavailable as e:
    log(f"video skipped: {e}")
    return {"path": None, "note": f"skipped: {e}"}


def _finished_run(run: Path, caller: str):
  """(config as a ConfigDict, metrics) of a finished study run folder, or a FileNotFoundError
  naming the missing file."""
  for f in ("config.json", "metrics.json"):
    if not (run / f).exists():
      raise FileNotFoundError(f"{caller}: {run / f} is missing; {run} is not a finished study run")
  return (
      ml_collections.ConfigDict(json.loads((run / "config.json").read_text())),
      json.loads((run / "metrics.json").read_text()),
  )


def evaluate_on(run, test_path, out, study: str = "all", log=print) -> dict:
  """Scores the classifiers of study ``study`` of a finished run folder on another labelled
  dataset folder ``test_path`` (e.g. the edges a SuperEdge planner's own robots planned and
  walked: ``experiments/navigate.py --config.examples_dir``); thresholds and the variance baseline
  come from the study's training data. Writes ``metrics.json`` and figures to ``out``; the
  run is left as it is."""
  run, test_path = Path(run), Path(test_path)
  c, _ = _finished_run(run, "evaluate_on")
  if not dataset.chunk_paths(test_path):
    raise FileNotFoundError(f"evaluate_on: test_path {test_path} holds no dataset chunks")
  studies = {name: n_tr for name, n_tr, _ in parse_studies(c.studies)}
  if study not in studies:
    raise ValueError(f"evaluate_on: study {study!r} is not one of {run}'s ({', '.join(studies)})")
  from superedge_jax.classifier import study as classifier_study

  sd = run / "studies" / study
  tr = _study_data(run, study, "train", studies[study])
  return classifier_study.evaluate_classifiers(
      classifier_config(c, tr, test_path, sd), sd, log=log, out=out
  )


def reevaluate(run, log=print) -> dict:
  """Evaluates the trained classifiers of a finished run folder again with this version's
  evaluation (new groupings such as ``by_distance``, new figures) and rewrites its studies'
  ``metrics.json``, the run's ``metrics.json`` and ``report.md``; datasets, checkpoints,
  timings and training figures stay as they were."""
  run = Path(run)
  c, metrics = _finished_run(run, "reevaluate")
  from superedge_jax.classifier import study as classifier_study

  for name, n_tr, n_te in parse_studies(c.studies):
    sd = run / "studies" / name
    if name not in metrics["studies"]:
      raise ValueError(
          f"reevaluate: study {name!r} of {run / 'config.json'} has no results in {run / 'metrics.json'}"
      )
    tr, te = _study_data(run, name, "train", n_tr), _study_data(run, name, "test", n_te)
    new = classifier_study.evaluate_classifiers(classifier_config(c, tr, te, sd), sd, log=log)
    if "train" in metrics["studies"][name]:
      new["train"] = metrics["studies"][name]["train"]
    metrics["studies"][name] = new
  write_json(run / "metrics.json", metrics)
  from superedge_jax.pipeline import report

  report.write_report(run, metrics)
  return metrics
