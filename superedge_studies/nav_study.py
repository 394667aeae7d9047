"""The navigation confirmation study in stages that each fit a short run, on any machine.

Stages, in order (``config.stages``):

  train      per training seed: the main job's collection and classifiers (``config.pipeline``,
             its ``train.seed`` set to the seed; the dataset is collected once and shared),
             the checkpoints of ``config.models`` kept under ``<work>/classifiers/seed<s>``;
  navigate   per model and seed: the naive planner against SuperEdge on ``config.nav.terrain``
             (:mod:`superedge_jax.navigation.study`, navigation seed = training seed), in
             ``config.nav.env_chunks`` env chunks, each written when done;
  pool       per model and SuperEdge planner: the seeds pooled and paired
             (:func:`superedge_jax.navigation.pool.pool`), ``pooled.json`` and ``report.md``.

A run does what is left, in that order. After every finished piece (a seed's training, an
env chunk) it writes into ``config.out`` what a later run needs: ``state.tar`` (checkpoints,
their run's config and metrics, navigation records), ``study.log`` (every run's log so far),
and once pooled, ``pooled.json`` and ``report.md``. A run given ``config.resume_from`` (an
earlier run's ``out``) unpacks its ``state.tar`` first, so it goes on on a fresh machine as on
the same one; a run that is killed loses at most the piece it was in. With
``config.time_budget_s`` > 0 a run stops before a piece that its kind's last duration says
would not fit, and says so: the next run resumes there.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import ml_collections

from superedge_jax.core.files import write_json
from superedge_jax.navigation import pool as navigation_pool
from superedge_jax.navigation import study as navigation_study
from superedge_jax.pipeline import presets
from superedge_studies.staged import OutOfTime, Staged  # noqa: F401 (OutOfTime: this module's runs raise it)
from superedge_jax.sim.locomotion import policy_by_name

STAGES = ("train", "navigate", "pool")
STATE = "state.tar"
LOG = "study.log"
# the navigation keys the study sets itself (per model and seed)
NAV_SET = ("classifier", "seed", "resume_dir", "config_from", "out")
KEPT = ("classifiers", "nav", "pooled.json", "report.md")  # what state.tar holds of the work folder


def get_config(preset: str = "cpu") -> ml_collections.ConfigDict:
  """``tiny`` (the test suite), ``cpu`` (a 2-core preview) or ``gpu`` (1,024 paired rollouts
  per seed on one GPU): the count-channel CNN on the tilted lidar with pits in training."""
  known = ("tiny", "cpu", "gpu")
  if preset not in known:
    raise ValueError(f"config.preset: unknown nav_study preset {preset!r}; known: {known}")
  c = ml_collections.ConfigDict()
  c.preset = preset
  c.work_dir = f"runs/nav_study_{preset}"
  c.out = ""  # where each run writes state.tar, study.log, pooled.json, report.md
  c.resume_from = ""  # an earlier run's out folder ("" = start from the work folder alone)
  c.time_budget_s = 0.0  # > 0: stop before a piece that would not fit
  c.stages = ",".join(STAGES)
  c.seeds = "0,1"
  c.models = "cnn_counts"
  p = presets.get_config({"tiny": "tiny", "cpu": "cpu_demo", "gpu": "gpu"}[preset])
  p.video.enabled = False
  p.models = c.models
  p.studies = "all"
  # navigate's keys but those set per model and seed here (the swept ones as comma lists)
  c.nav = navigation_study.section(drop=NAV_SET, envs=1024, env_chunks=4)
  if preset == "tiny":
    p.models = c.models = "linear"
    p.test_terrain = p.collect.terrain  # one collector program for both sets
    c.nav.update({"terrain": "tiny_test", "envs": 2, "env_chunks": 2, "replans": 3})
  else:  # the switches of the count-channel result: pits in training, lidar tilted 20 deg, voxel memory
    p.collect.terrain, p.lidar.pitch_deg, p.memory.policy = "train_pits", 20.0, "voxel"
  if preset == "cpu":
    p.train_chunks, p.test_chunks = 20, 3
    c.nav.update({"envs": 64, "env_chunks": 2})
  if preset == "gpu":
    p.collect.num_envs, p.train_chunks, p.test_chunks = 2048, 3, 1
    p.train.epochs = 10
  c.pipeline = p
  return c


def validate(c) -> dict:
  """The parsed lists of a config, or one ValueError naming the key and the allowed values."""
  stages = [s for s in str(c.stages).split(",") if s]
  bad = [s for s in stages if s not in STAGES]
  if bad or not stages:
    raise ValueError(f"config.stages={c.stages!r}: each of {STAGES}, comma-separated")
  try:
    seeds = [int(s) for s in str(c.seeds).split(",")]
  except ValueError:
    raise ValueError(f"config.seeds={c.seeds!r} must be a comma list of integers") from None
  if len(set(seeds)) != len(seeds):
    raise ValueError(
        f"config.seeds={c.seeds!r} repeats a seed: pooled rollouts must be independent"
    )
  models = [m for m in str(c.models).split(",") if m]
  missing = [m for m in models if m not in str(c.pipeline.models).split(",")]
  if not models or missing:
    raise ValueError(
        f"config.models={c.models!r}: each must be one of config.pipeline.models={c.pipeline.models!r}"
    )
  if not c.out:
    raise ValueError("config.out: a folder to write the run's state into is required")
  nav = _nav_config(c, "unused", seeds[0], "unused")
  return {
      "stages": stages,
      "seeds": seeds,
      "models": models,
      "weights": nav.risk_weights,
      "thresholds": nav.block_thresholds,
      "hystereses": nav.hystereses,
  }


def _nav_config(c, model, seed, work) -> navigation_study.NavigationConfig:
  w = Path(work)
  return navigation_study.config_from_dict(
      c.nav,
      "config.nav",
      classifier=str(w / "classifiers" / f"seed{seed}" / model),
      seed=seed,
      resume_dir=str(w / "nav" / model / f"seed{seed}"),
      config_from=str(w / "classifiers" / "config.json"),
  )


class StagedRun(Staged):
  """One run of the staged study: unpack, do what is left, write the state after each piece."""

  LOG = LOG
  KEPT = KEPT

  def __init__(self, c, log=print):
    self.c, self.p = c, validate(c)
    super().__init__(c.work_dir, c.out, c.resume_from, c.time_budget_s, log)

  def train(self, seed, policy):
    from superedge_jax.pipeline import study

    dst = self.work / "classifiers" / f"seed{seed}"
    if all((dst / m).exists() for m in self.p["models"]) and (dst / "metrics.json").exists():
      return
    self.piece("train", f"training seed {seed}")
    p = ml_collections.ConfigDict(self.c.pipeline.to_dict())
    p.run_dir, p.train.seed = str(self.work / "train"), seed
    metrics = study.run_study(p, policy, log=self.log)
    ck = self.work / "train" / "studies" / "all" / "checkpoints"
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    for m in self.p["models"]:
      shutil.copytree(ck / m, tmp / m)
    write_json(
        tmp / "metrics.json",
        {m: metrics["studies"]["all"]["models"][m] for m in self.p["models"]},
        default=str,
    )
    shutil.copyfile(self.work / "train" / "config.json", self.work / "classifiers" / "config.json")
    shutil.rmtree(dst, ignore_errors=True)
    os.replace(tmp, dst)
    self.finished()
    self.log(f"training seed {seed}: done ({self.last['train']:.0f} s)")

  def navigate(self, model, seed):
    cfg = _nav_config(self.c, model, seed, self.work)
    names = [
        "naive",
        *navigation_study.planner_names(
            self.p["weights"], self.p["thresholds"], self.p["hystereses"]
        ),
    ]
    if all((Path(cfg.resume_dir) / f"{n}.json").exists() for n in names):
      return
    run = navigation_study.NavigationRun(
        cfg,
        policy_by_name(cfg.policy),
        log=self.log,
        time_planner=False,
        before_chunk=lambda name: self.piece("navigate", f"{model} seed {seed} {name}"),
    )
    run.run()
    if self.open is not None:
      self.finished()

  def pool(self):
    pooled = {}
    for m in self.p["models"]:
      dirs = [self.work / "nav" / m / f"seed{s}" for s in self.p["seeds"]]
      pooled[m] = {}
      for n in navigation_study.planner_names(
          self.p["weights"], self.p["thresholds"], self.p["hystereses"]
      ):
        res = navigation_pool.pool(
            dirs, n, vary=("classifier",)
        )  # one classifier per training seed
        res["runs"] = res["baseline_runs"] = [
            str(d.relative_to(self.work)) for d in dirs
        ]  # the same on any machine
        pooled[m][n] = res
    write_json(self.work / "pooled.json", pooled)
    (self.work / "report.md").write_text(report(pooled, self.work))
    for f in ("pooled.json", "report.md"):
      shutil.copyfile(self.work / f, self.out / f)

  def run(self, policy=None) -> bool:
    """Does what is left; True once every asked stage is done, False when the budget stopped it."""
    self.unpack()
    if policy is None and "train" in self.p["stages"]:
      policy = policy_by_name(self.c.pipeline.policy)
    try:
      for stage in STAGES:
        if stage not in self.p["stages"]:
          continue
        if stage == "train":
          for s in self.p["seeds"]:
            self.train(s, policy)
        elif stage == "navigate":
          for m in self.p["models"]:
            for s in self.p["seeds"]:
              self.navigate(m, s)
        else:
          self.pool()
    except OutOfTime as e:  # the state was written before the piece that did not fit
      self.log(f"{e}; a run with config.resume_from={self.out} goes on from there")
      return False
    self.close()
    self.log(f"nav_study: every stage done ({time.perf_counter() - self.t0:.0f} s this run)")
    return True


def _ratio(r) -> str:
  if r["ratio"] is None:
    return "undefined"
  return f"x{r['ratio']:.2f}" + (
      f" [{r['low']:.2f}, {r['high']:.2f}]" if r["low"] is not None else ""
  )


def _row(name, s, ratios="- | -", pair="-") -> str:
  t = "-" if s["time_to_goal_s"] is None else f"{s['time_to_goal_s']:.1f} s"
  length = "-" if s["path_length_m"] is None else f"{s['path_length_m']:.1f} m"
  return (
      f"| {name} | {s['rollouts']} | {s['success_rate']:.1%} | {s['fall_rate']:.1%} | {s['stuck_rate']:.1%} | "
      f"{s['timeout_or_running_rate']:.1%} | {t} | {length} | {ratios} | {pair} |"
  )


def report(pooled, work) -> str:
  """The pooled comparison as a Markdown table per model, with each seed's test AUC / AP."""
  lines = ["# Navigation confirmation", ""]
  for m, by_planner in pooled.items():
    lines += [f"## {m}", ""]
    for f in sorted((Path(work) / "classifiers").glob("seed*/metrics.json")):
      v = json.loads(f.read_text())[m]
      lines.append(f"- {f.parent.name}: test AUC {v['auc']:.3f}, AP {v['ap']:.3f}")
    lines += [
        "",
        "| planner | rollouts | success | falls | stuck | still walking | time to goal | path | "
        "fall ratio [95%] | success ratio [95%] | both finished: time, path (rollouts) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for i, (name, res) in enumerate(by_planner.items()):
      g, base = res["paired_goal"], res["baseline"]
      pair = (
          lambda w: "-"
          if g["time_to_goal_s"] is None
          else f"{g['time_to_goal_s'][w]:.1f} s, {g['path_length_m'][w]:.1f} m ({g['both_reached_goal']})"
      )
      if i == 0:
        lines.append(_row(base, res["summary"][base], pair=pair("first")))
      lines.append(
          _row(
              name,
              res["summary"][name],
              f"{_ratio(res['fall_ratio'])} | {_ratio(res['success_ratio'])}",
              pair("second"),
          )
      )
    lines.append("")
  return "\n".join(lines)
