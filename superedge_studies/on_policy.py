"""On-policy data rounds: the SuperEdge planner collects its own training data.

In: a config (:func:`get_config`; ``experiments/on_policy.py`` is its entry point) naming a
finished main-job run (its training and test datasets, its classifier ``model``, its
collection settings). Round 0 is the run's own classifier. Each round r = 1..R:

1. the SuperEdge planner with round r-1's classifier walks the training terrain
   (``collect.terrain``) and writes the edges it planned, labelled by its own walk;
2. the classifier is trained again on the run's training data and the edges of rounds 1..r;
3. it is scored on the run's held-out test set.

Every round then navigates on ``nav.terrain`` against the naive planner (the same terrains,
starts and goals each round) and its classifier is scored on the edges its own planner led
over there. Out, in ``config.out`` (default ``<run>/on_policy``): ``round_<r>/`` (collect/,
examples/, union/, studies/all/, nav/, nav_examples/, own_edges/) and ``rounds.json`` /
``rounds.md``: per round the training size, test AUC / AP, AUC / AP on the planner's own
edges, success, falls, stuck and still walking. Every step is skipped where its output is on
disk (navigation resumes per env chunk), so the same command goes on where a killed one
stopped.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import ml_collections
import numpy as np

from superedge_jax.core.files import write_json
from superedge_jax.classifier import study
from superedge_jax.data import dataset
from superedge_jax.navigation import study as navigation_study
from superedge_jax.pipeline import study as pipeline_study
from superedge_jax.sim.locomotion import policy_by_name

PRESETS = ("tiny", "cpu", "gpu")


# the navigation keys each round sets itself
NAV_SET = (
    "classifier",
    "policy",
    "resume_dir",
    "config_from",
    "out",
    "naive_from",
    "examples_dir",
    "naive",
)


def get_config(preset: str = "cpu") -> ml_collections.ConfigDict:
  """``tiny`` (the test suite), ``cpu`` (a 2-core measurement) or ``gpu`` (one GPU)."""
  if preset not in PRESETS:
    raise ValueError(f"config.preset: unknown on_policy preset {preset!r}; known: {PRESETS}")
  c = ml_collections.ConfigDict()
  c.preset = preset
  c.run = ""  # a finished main-job run folder
  c.model = "cnn"  # its checkpoint <run>/studies/all/checkpoints/<model>, trained again each round
  c.rounds = 2
  c.out = ""  # "" = <run>/on_policy
  c.epochs = 0  # > 0: train this many epochs (0: the run's own train.epochs)
  c.policy = ""
  envs, chunks, replans = {"tiny": (2, 1, 3), "cpu": (32, 1, 60), "gpu": (1024, 4, 60)}[preset]
  c.collect = ml_collections.ConfigDict(
      {"terrain": "train", "envs": envs, "env_chunks": chunks, "replans": replans, "seed": 100}
  )
  # navigate's keys but those each round sets; collect's terrain .. seed replace them while collecting
  c.nav = navigation_study.section(
      drop=NAV_SET, envs=envs, env_chunks=chunks, replans=replans, seed=0
  )
  if preset == "tiny":
    c.collect.terrain, c.nav.terrain = "tiny_train", "tiny_test"
  return c


def validate(c) -> dict:
  """The run's config and the checkpoint, or one ValueError naming the key."""
  if not c.run:
    raise ValueError("config.run: a finished main-job run folder is required")
  rc, _ = pipeline_study._finished_run(Path(c.run), "on_policy")
  if c.model not in str(rc.models).split(","):
    raise ValueError(f"config.model={c.model!r} must be one of the run's models ({rc.models})")
  if int(c.rounds) < 1 or int(c.epochs) < 0:
    raise ValueError(
        f"config.rounds >= 1 and config.epochs >= 0 required; got {c.rounds}, {c.epochs}"
    )
  for sec in ("collect", "nav"):
    s = c[sec]
    if (
        int(s.envs) < 1
        or int(s.env_chunks) < 1
        or int(s.envs) % int(s.env_chunks)
        or int(s.replans) < 1
    ):
      raise ValueError(
          f"config.{sec}: envs >= 1, divisible by env_chunks >= 1, and replans >= 1 required; got "
          f"{s.envs}, {s.env_chunks}, {s.replans}"
      )
  _nav_config(c, sec="nav", classifier="unused", resume_dir="unused").validate()
  return {"run_config": rc, "out": Path(c.out or Path(c.run) / "on_policy")}


def _nav_config(c, sec, classifier, resume_dir, **kw) -> navigation_study.NavigationConfig:
  """Section ``sec``'s navigation (``collect``'s terrain, envs, env_chunks, replans and seed
  replace ``nav``'s while collecting) with ``nav``'s planner."""
  own = {k: c[sec][k] for k in c[sec]} if sec != "nav" else {}
  return navigation_study.config_from_dict(
      c.nav,
      "config.nav",
      classifier=str(classifier),
      policy=str(c.policy),
      resume_dir=str(resume_dir),
      config_from=str(c.run),
      **own,
      **kw,
  )


def _link_union(dst: Path, sources) -> Path:
  """``dst`` as a dataset folder of links to every chunk of ``sources``, numbered in order."""
  files = [f for s in sources for f in dataset.chunk_paths(s)]
  tmp = dst.with_name(dst.name + ".tmp")
  tmp.mkdir(parents=True, exist_ok=True)
  for i, f in enumerate(files):
    link = dataset.chunk_file(tmp, i)
    if not link.exists():
      os.symlink(Path(f).resolve(), link)
  os.replace(tmp, dst)
  return dst


def _scores(summary, model) -> dict:
  """A model's and the variance baseline's AUC / AP (None where the edges hold one class)."""
  m = summary["models"]
  get = lambda k, key: m[k][key] if k in m else None
  return {
      "auc": get(model, "auc"),
      "ap": get(model, "ap"),
      "variance_auc": get("variance", "auc"),
      "variance_ap": get("variance", "ap"),
      "n": summary["n_test"],
      "positives": summary["positive_fraction"],
  }


class Rounds:
  """The steps of the rounds (see the module doc), each skipped where its output exists."""

  def __init__(self, c, log=print, policy=None):
    p = validate(c)
    self.c, self.rc, self.out, self.log = c, p["run_config"], p["out"], log
    self.run = Path(c.run)
    self.policy = policy_by_name(str(c.policy)) if policy is None else policy
    nav = _nav_config(c, "nav", "unused", "unused")
    self.planner = next(
        iter(navigation_study.planner_names(nav.risk_weights, nav.block_thresholds, nav.hystereses))
    )

  def classifier_config(self, train_path, test_path, workdir):
    cc = pipeline_study.classifier_config(self.rc, train_path, test_path, workdir)
    cc.models = self.c.model
    if int(self.c.epochs) > 0:
      cc.train.epochs = int(self.c.epochs)
    return cc

  def checkpoint(self, r) -> Path:
    root = self.run if r == 0 else self.out / f"round_{r}"
    return root / "studies" / "all" / "checkpoints" / self.c.model

  def train_path(self, r) -> Path:
    return self.run / "dataset" / "train" if r == 0 else self.out / f"round_{r}" / "union"

  def collect(self, r):
    """Steps 1-3 of round r; returns its test scores."""
    rd = self.out / f"round_{r}"
    ex = rd / "examples"
    if not (ex / self.planner).exists() or not dataset.chunk_paths(ex / self.planner):
      navigation_study.NavigationRun(
          _nav_config(
              self.c,
              "collect",
              self.checkpoint(r - 1),
              rd / "collect",
              naive=False,
              examples_dir=str(ex),
          ),
          self.policy,
          log=self.log,
          time_planner=False,
      ).run()
    union = rd / "union"
    if not union.exists():
      _link_union(
          union,
          [self.run / "dataset" / "train"]
          + [self.out / f"round_{i}" / "examples" / self.planner for i in range(1, r + 1)],
      )
    sd = rd / "studies" / "all"
    cc = self.classifier_config(union, self.run / "dataset" / "test", sd)
    if not (sd / "metrics.json").exists():
      study.train_classifiers(cc, sd, log=self.log)
      study.evaluate_classifiers(cc, sd, log=self.log)
    return json.loads((sd / "metrics.json").read_text())["summary"]

  def navigate(self, r) -> dict:
    """Round r's navigation against the naive planner, and its classifier on its own edges."""
    rd = self.out / f"round_{r}"
    naive_from = () if r == 0 else (str(self.out / "round_0" / "nav"),)
    res = navigation_study.NavigationRun(
        _nav_config(
            self.c,
            "nav",
            self.checkpoint(r),
            rd / "nav",
            naive_from=naive_from,
            examples_dir=str(rd / "nav_examples"),
        ),
        self.policy,
        log=self.log,
        time_planner=False,
    ).run()
    own, edges = rd / "own_edges", rd / "nav_examples" / self.planner
    if not (own / "metrics.json").exists():
      y = dataset.load_field(edges, "label")
      if np.unique(y).size < 2:  # no AUC: the planner's edges hold one class only
        write_json(
            own / "metrics.json",
            {
                "summary": {
                    "n_test": int(y.size),
                    "positive_fraction": float(y.mean()) if y.size else None,
                    "models": {},
                }
            },
        )
      else:
        sd = self.checkpoint(r).parent.parent
        study.evaluate_classifiers(
            self.classifier_config(self.train_path(r), edges, sd), sd, log=self.log, out=own
        )
    return {
        "navigation": res,
        "own_edges": json.loads((own / "metrics.json").read_text())["summary"],
    }

  def row(self, r, test, nav) -> dict:
    s, n = nav["navigation"][self.planner], nav["navigation"]["naive"]
    return {
        "round": r,
        "train_examples": int(len(dataset.load_field(self.train_path(r), "label"))),
        "test": _scores(test, self.c.model),
        "own_edges": _scores(nav["own_edges"], self.c.model),
        "success": s["success_rate"],
        "falls": s["fall_rate"],
        "stuck": s["stuck_rate"],
        "still_walking": s["timeout_or_running_rate"],
        "naive_success": n["success_rate"],
        "naive_falls": n["fall_rate"],
        "planner": self.planner,
    }

  def run_all(self) -> list:
    rows = []
    for r in range(int(self.c.rounds) + 1):
      test = (
          json.loads((self.run / "studies" / "all" / "metrics.json").read_text())["summary"]
          if r == 0
          else self.collect(r)
      )
      rows.append(self.row(r, test, self.navigate(r)))
      self.log(f"round {r}: {json.dumps(rows[-1])}")
    write_json(self.out / "rounds.json", {"config": self.c.to_dict(), "rounds": rows})
    (self.out / "rounds.md").write_text(table(rows))
    return rows


def table(rows) -> str:
  """The rounds as a Markdown table."""
  f = lambda x: "-" if x is None or not np.isfinite(x) else f"{x:.3f}"
  lines = [
      "| round | training edges | test AUC / AP | own edges AUC / AP (n) | success | falls | stuck | still "
      "walking | naive success / falls |",
      "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
  ]
  for w in rows:
    t, o = w["test"], w["own_edges"]
    lines.append(
        f"| {w['round']} | {w['train_examples']:,} | {f(t['auc'])} / {f(t['ap'])} | {f(o['auc'])} / "
        f"{f(o['ap'])} ({o['n']:,}) | {w['success']:.1%} | {w['falls']:.1%} | {w['stuck']:.1%} | "
        f"{w['still_walking']:.1%} | {w['naive_success']:.1%} / {w['naive_falls']:.1%} |"
    )
  return "\n".join(lines) + "\n"


def run(c, log=print, policy=None) -> list:
  """Every round of the config (see the module doc); the per-round rows. ``policy``: a
  locomotion policy callable in place of the one ``config.policy`` names (tests)."""
  return Rounds(c, log, policy).run_all()
