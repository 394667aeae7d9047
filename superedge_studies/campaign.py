"""The GPU-sized results in one resumable campaign: the classifier at scale, the navigation
confirmation, the rest of the classifier's studies and the speed figures, in that order.

In: a config (:func:`get_config`; ``experiments/gpu_campaign.py`` is its entry point). Out,
in ``config.out`` after every finished piece (:class:`superedge_studies.staged.Staged`):
``state.tar`` (the checkpoints, the run's config and metrics, the pieces' results and
resumable rows), ``campaign.log``, ``results.json`` (every finished piece's figures) and
``gpu_campaign.json`` (the headline figures, a section per step once its pieces are done; a
section not measured yet is absent). ``config.publish`` names a second place for the
headline file (``docs/data/gpu_campaign.json``): a run given ``resume_from`` with nothing left
to do writes it from the earlier runs' results, never by hand.

Pieces (``config.pieces``), in order (navigation right after the main job: it needs only the
checkpoints in the state, not the dataset, so a fresh machine starts it at once):

  main_job   the main job at the preset (collection, the classifiers over seeds beside the
             baselines, the privileged ceiling): ``run/metrics.json``;
  navigate   per training seed, the naive planner against SuperEdge with that seed's
             checkpoint of the best model, in env chunks (each resumed);
  pool       the seeds pooled and paired (``navigation.pool``);
  curve      the learning curve's large end on that dataset (the state written before each
             row, a row resumed only if it did not finish);
  bound      the label-noise bound on the dataset's own labels (``superedge_studies.label_bound``);
  speed      the physics, lidar and collection-loop benchmarks (``benchmarks/``).

The dataset is not carried between machines (it is too large): a piece that needs it on a
fresh machine collects it again, chunk by chunk as the main job does, with the same seeds
(collection is deterministic in its keys), and the main job's classifiers, restored from the
state, are not trained again.
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import ml_collections
import numpy as np

from superedge_jax.classifier import metrics as classifier_metrics
from superedge_jax.classifier import selection
from superedge_jax.classifier import study as classifier_study
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import train
from superedge_jax.data import dataset as data_dataset
from superedge_jax.core.files import write_json
from superedge_jax.navigation import pool as navigation_pool
from superedge_jax.navigation import study as navigation_study
from superedge_studies import label_bound
from superedge_jax.pipeline import presets
from superedge_jax.pipeline import study
from superedge_studies.staged import OutOfTime, Staged
from superedge_jax.sim.locomotion import policy_by_name

# the navigation keys the campaign sets itself (per training seed)
NAV_SET = ("classifier", "policy", "seed", "resume_dir", "config_from", "out")
PIECES = ("main_job", "navigate", "pool", "curve", "bound", "speed")
RESULTS = "results.json"
HEADLINE = "gpu_campaign.json"
COMMAND = "python -m experiments.gpu_campaign --config=experiments/configs/campaign.py:gpu --config.out=OUT"


def get_config(preset: str = "gpu") -> ml_collections.ConfigDict:
  """``gpu`` (one GPU, in runs of a few minutes) or ``tiny`` (the test suite's smoke run)."""
  if preset not in ("tiny", "gpu"):
    raise ValueError(f"config.preset: unknown campaign preset {preset!r}; known: ('tiny', 'gpu')")
  c = ml_collections.ConfigDict()
  c.preset = preset
  c.work_dir = f"runs/campaign_{preset}"
  c.out = ""
  c.resume_from = ""
  c.time_budget_s = 0.0
  c.pieces = ",".join(PIECES)
  c.publish = ""  # a second path for the headline file, e.g. docs/data/gpu_campaign.json
  p = presets.get_config(preset)
  p.ceiling, p.video.enabled = True, False
  if preset == "gpu":
    p.collect.num_envs, p.train_chunks, p.test_chunks = 2048, 2, 1  # about 300k training edges
    p.models = "rescnn,cnn"
    p.train.epochs = 15  # a model's seeds, observed and privileged, inside one run of a few minutes
  c.pipeline = p
  c.curve = ml_collections.ConfigDict(
      {
          "sizes": "20000,50000,100000,200000" if preset == "gpu" else "12,24",
          "heights": "observed,true",
          "model": "rescnn" if preset == "gpu" else "linear",
      }
  )
  c.bound = label_bound.get_config("gpu" if preset == "gpu" else "tiny")
  if preset == "gpu":
    c.bound.envs = 512  # 4,096 rollouts continued per round: a round inside a run of a few minutes
  # navigate's keys but those set per seed here; seeds: the training seeds navigated
  c.nav = navigation_study.section(drop=NAV_SET, envs=1024, env_chunks=2, seeds=2)
  c.speed = ml_collections.ConfigDict({"envs": 8192, "limit_s": 240})
  if preset == "tiny":
    c.nav.update({"terrain": "tiny_test", "envs": 2, "env_chunks": 1, "replans": 3, "seeds": 1})
    c.speed.update({"envs": 2})
  return c


def validate(c) -> list:
  """The pieces to run, or one ValueError naming the key and the allowed values."""
  pieces = [p for p in str(c.pieces).split(",") if p]
  if not pieces or any(p not in PIECES for p in pieces):
    raise ValueError(f"config.pieces={c.pieces!r}: each of {PIECES}, comma-separated")
  if not c.out:
    raise ValueError("config.out: a folder to write the campaign's state into is required")
  if not 1 <= int(c.nav.seeds) <= int(c.pipeline.train.seeds):
    raise ValueError(
        f"config.nav.seeds: 1 <= seeds <= config.pipeline.train.seeds (one checkpoint per "
        f"training seed) required, got {c.nav.seeds}"
    )
  navigation_study.config_from_dict(c.nav, "config.nav", ignore=("seeds",), classifier="unused")
  return pieces


class Campaign(Staged):
  """One run of the campaign: unpack, do the pieces not done yet, write the state after each."""

  LOG = "campaign.log"
  KEPT = (
      "run/config.json",
      "run/metrics.json",
      "run/dataset_summary.json",
      "run/report.md",
      "run/studies/all/checkpoints",
      "run/studies/all/privileged/checkpoints",
      "run/studies/all/metrics.json",
      "run/studies/all/privileged/metrics.json",
      "curve.json",
      "bound",
      "nav",
      "speed",  # the benchmarks' rows: a run cut off between two goes on from the next
      RESULTS,
  )

  def __init__(self, c, log=print, policy=None):
    """``policy``: the locomotion policy (default: the one ``config.pipeline.policy`` names)."""
    self.c, self.pieces = c, validate(c)
    super().__init__(c.work_dir, c.out, c.resume_from, c.time_budget_s, log)
    self.run_dir = self.work / "run"
    self.policy = policy

  # -- results --------------------------------------------------------------------------------
  def results(self) -> dict:
    f = self.work / RESULTS
    return json.loads(f.read_text()) if f.exists() else {}

  def record(self, piece, value):
    """A finished piece's figures, stamped with this machine's device and the date."""
    res = self.results()
    dev = jax.devices()[0]
    res[piece] = {
        **value,
        "device": getattr(dev, "device_kind", str(dev)),
        "date": datetime.date.today().isoformat(),
    }
    write_json(self.work / RESULTS, res, default=str)
    write_json(self.out / RESULTS, res, default=str)

  def main_config(self):
    p = ml_collections.ConfigDict(self.c.pipeline.to_dict())
    p.run_dir = str(self.run_dir)
    return p

  def the_policy(self):
    if self.policy is None:
      self.policy = policy_by_name(self.c.pipeline.policy)
    return self.policy

  # -- the pieces -----------------------------------------------------------------------------
  def main_job(self):
    """The main job, one model more at a time (it resumes from its chunks and skips the
    classifiers already trained), the state written after each: a run cut off, or gone on on
    a fresh machine, trains only the models not done yet."""
    models = [m for m in str(self.c.pipeline.models).split(",") if m]
    done = self.run_dir / "metrics.json"
    for i in range(len(models)):
      if (
          i < len(models) - 1
          and done.exists()
          and set(models[: i + 1]) <= set(json.loads(done.read_text())["studies"]["all"]["models"])
      ):
        continue  # trained and evaluated by an earlier run
      self.piece("main_job", f"the main job with {models[i]}")
      p = self.main_config()
      p.models = ",".join(models[: i + 1])
      metrics = study.run_study(p, self.the_policy(), log=self.log)
      self.finished()
    self.record("main_job", classifier_figures(metrics, self.run_dir))

  def dataset(self) -> ml_collections.ConfigDict:
    """The classifier config on the run's dataset, collected again where it is not here."""
    p = self.main_config()
    if not list((self.run_dir / "dataset" / "test").glob("chunk_*.npz")):
      self.log("the dataset is not on this machine: collecting it again with the run's seeds")
      study.collect_datasets(p, study.validate(p), self.run_dir, self.the_policy(), self.log)
    return study.classifier_config(
        p,
        str(self.run_dir / "dataset" / "train"),
        str(self.run_dir / "dataset" / "test"),
        str(self.work / "curve_work"),
    )

  def curve(self):
    cc = self.dataset()
    cc.models = str(self.c.curve.model)
    sizes = [int(s) for s in str(self.c.curve.sizes).split(",")]
    res = selection.learning_curve(
        cc,
        sizes,
        self.work / "curve.json",
        tuple(str(self.c.curve.heights).split(",")),
        log=self.log,
        before_row=self.piece,
    )
    if self.open is not None:
      self.finished()
    self.record("curve", {"trends": res["trends"], "rows": res["rows"]})

  def bound(self):
    b = ml_collections.ConfigDict(self.c.bound.to_dict())
    b.run, b.out, b.models = str(self.run_dir), str(self.work / "bound"), self.best_model()
    res = label_bound.run(
        b,
        self.the_policy(),
        log=self.log,
        before_round=lambda i: self.piece("bound", f"bound round {i}"),
    )
    if self.open is not None:
      self.finished()
    self.record("bound", {k: v for k, v in res.items() if k != "config"})

  def best_model(self) -> str:
    return self.results()["main_job"]["best_model"]

  def nav_config(self, seed: int) -> navigation_study.NavigationConfig:
    n = self.c.nav
    ck = classifier_study.checkpoint_dir(self.run_dir / "studies" / "all", self.best_model(), seed)
    return navigation_study.config_from_dict(
        n,
        "config.nav",
        ignore=("seeds",),
        classifier=str(ck),
        policy=str(self.c.pipeline.policy),
        seed=seed,
        resume_dir=str(self.work / "nav" / f"seed{seed}"),
        config_from=str(self.run_dir / "config.json"),
    )

  def navigate(self):
    for seed in range(int(self.c.nav.seeds)):
      run = navigation_study.NavigationRun(
          self.nav_config(seed),
          self.the_policy(),
          log=self.log,
          time_planner=seed == 0,
          before_chunk=lambda name, s=seed: self.piece("navigate", f"navigation seed {s} {name}"),
      )
      run.run()
      if self.open is not None:
        self.finished()
    self.record("navigate", {"seeds": int(self.c.nav.seeds)})

  def pool(self):
    dirs = [self.work / "nav" / f"seed{s}" for s in range(int(self.c.nav.seeds))]
    cfg = self.nav_config(0)
    name = next(
        iter(navigation_study.planner_names(cfg.risk_weights, cfg.block_thresholds, cfg.hystereses))
    )
    res = navigation_pool.pool(dirs, name, vary=("classifier",))
    first = json.loads((dirs[0] / f"{name}.json").read_text())["result"]  # {config, result}
    res["replan_s"] = first.get("planning_s_per_replan_all_envs")
    res["replan_envs"] = first.get("planning_envs")
    self.record("pool", {"planner": name, **res})

  def speed(self):
    out = self.work / "speed"
    out.mkdir(parents=True, exist_ok=True)
    n = int(self.c.speed.envs)
    runs = {
        "physics": ["benchmarks.bench_physics", f"--config.envs={n}", "--config.steps=500"],
        "lidar": [
            "benchmarks.bench_lidar",
            f"--config.envs={n}",
            "--config.azimuths=180",
            "--config.max_range=10",
            "--config.variants=pooled",
        ],
        "loop": [
            "benchmarks.bench_collect",
            f"--config.envs={n}",
            "--config.replans=10",
            "--config.azimuths=180",
        ],
    }
    rows = {}
    for name, cmd in runs.items():
      f = out / f"{name}.json"
      if not f.exists():
        self.piece("speed", f"the {name} benchmark")
        subprocess.run(
            [sys.executable, "-m", *cmd, f"--config.out={f}"],
            check=True,
            timeout=float(self.c.speed.limit_s),
            env=dict(os.environ),
        )
        self.finished()
      rows[name] = json.loads(f.read_text())["results"][0]
    self.record("speed", speed_figures(rows, n))

  # -- the run --------------------------------------------------------------------------------
  def run(self) -> bool:
    """Does what is left; True once every asked piece is done, False when the budget stopped it."""
    self.unpack()
    try:
      for piece in self.pieces:
        if piece in self.results():
          continue
        if piece in ("curve", "bound", "navigate") and "main_job" not in self.results():
          raise ValueError(f"config.pieces: {piece} needs main_job's results (run it first)")
        if piece == "pool" and "navigate" not in self.results():
          raise ValueError("config.pieces: pool needs navigate's results (run it first)")
        if piece not in (
            "main_job",
            "curve",
            "bound",
            "navigate",
            "speed",
        ):  # those time their own sub-pieces
          self.piece(piece, piece)
        getattr(self, piece)()
        self.close()
        self.log(f"campaign: {piece} done ({self.spent():.0f} s this run)")
        self.headline()
    except OutOfTime as e:
      self.log(f"{e}; a run with config.resume_from={self.out} goes on from there")
      return False
    self.close()
    self.headline()
    self.log(f"campaign: every asked piece done ({self.spent():.0f} s this run)")
    return True

  def headline(self):
    h = headline(self.results())
    write_json(self.out / HEADLINE, h)
    if self.c.publish:
      write_json(self.c.publish, h)


def classifier_figures(metrics: dict, run: Path) -> dict:
  """The main job's headline: the best learned model (test AUC, and at look-ahead 0-1 from
  its checkpoint), the tree baseline, the best privileged model, the training edges and the
  collection's labelled edges per hour."""
  s = metrics["studies"]["all"]
  best = max(s["learned"], key=lambda m: s["models"][m]["auc"])
  test = data_dataset.load_labelled(run / "dataset" / "test", metrics.get("label", "failure"))
  near = np.asarray(test.lookahead) <= 1
  predict, _, _ = classifier_checkpoints.load_classifier(
      classifier_study.checkpoint_dir(run / "studies" / "all", best, 0)
  )
  p = np.asarray(predict(jax.tree.map(lambda a: np.asarray(a)[near], test)))
  priv = s.get("privileged", {})
  t = metrics["timings"]
  edges = metrics["dataset"]["train"]["examples"] + metrics["dataset"]["test"]["examples"]
  return {
      "train_edges": int(metrics["dataset"]["train"]["examples"]),
      "best_model": best,
      "best_auc": float(s["models"][best]["auc"]),
      "best_auc_seeds": s["models"][best].get("auc_seeds"),
      "best_auc_lookahead_0_1": float(
          classifier_metrics.evaluate(np.asarray(test.label)[near], p)["auc"]
      ),
      "tree_auc": float(s["models"]["tree"]["auc"]) if "tree" in s["models"] else None,
      "privileged_auc": max(
          (float(priv["models"][m]["auc"]) for m in priv.get("learned", ())), default=None
      ),
      "labelled_edges_per_hour": edges / max(float(t["collection_chunks_s"]), 1e-9) * 3600.0,
  }


def speed_figures(rows: dict, envs: int) -> dict:
  """The speed headline from the benchmarks' first rows."""
  loop = rows["loop"]
  return {
      "envs": envs,
      "physics_steps_per_s": rows["physics"]["env_steps_per_s"],
      "lidar_rays_per_s": rows["lidar"]["rays_per_s"],
      "loop_vs_physics": loop["ratio_full_to_physics"],
      "labelled_edges_per_hour": loop["labelled_edges_per_min"] * 60.0,
  }


def headline(res: dict) -> dict:
  """The headline sections of the finished steps (a step's section only once its pieces are
  done), each with the device and date of the piece that measured it."""
  stamp = lambda r: {"device": r["device"], "date": r["date"], "command": COMMAND}
  out = {}
  if "main_job" in res:
    m = res["main_job"]
    out["classifier"] = {
        **stamp(m),
        **{
            k: m[k]
            for k in (
                "train_edges",
                "best_model",
                "best_auc",
                "best_auc_lookahead_0_1",
                "tree_auc",
                "privileged_auc",
            )
        },
    }
  if "pool" in res:
    p = res["pool"]
    name = p["planner"]
    out["navigation"] = {
        **stamp(p),
        "paired_per_seed": int(p["summary"][name]["rollouts"])
        // max(int(res["navigate"]["seeds"]), 1),
        "seeds": int(res["navigate"]["seeds"]),
        "falls_ratio": p["fall_ratio"]["ratio"],
        "falls_ratio_ci": [p["fall_ratio"]["low"], p["fall_ratio"]["high"]],
        "success_ratio": p["success_ratio"]["ratio"],
        "still_walking_share": p["summary"][name]["timeout_or_running_rate"],
        f"replan_s_{p['replan_envs']}": p["replan_s"],
    }
  if "speed" in res:
    s, n = res["speed"], res["speed"]["envs"]
    out["speed"] = {
        **stamp(s),
        f"physics_steps_per_s_{n}": s["physics_steps_per_s"],
        "lidar_rays_per_s": s["lidar_rays_per_s"],
        f"loop_vs_physics_{n}": s["loop_vs_physics"],
        "labelled_edges_per_gpu_hour": s["labelled_edges_per_hour"],
    }
  return out
