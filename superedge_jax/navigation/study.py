"""Closed-loop navigation: the naive planner against SuperEdge planners (the trained
classifier as lazy edge evaluator) on the same terrains, starts and goals.

Every planner drives the same envs from the same keys; rollout 0 of every env is compared.
The envs run in ``env_chunks`` jitted calls; each finished chunk, and each planner once all
its chunks are, is written to ``resume_dir`` (see :mod:`superedge_jax.navigation.resume`),
so that a killed run goes on inside a planner and loses at most its current chunk.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import os
import shutil
import threading
import time
from pathlib import Path

import jax
import ml_collections
from ml_collections import config_dict

from superedge_jax.classifier import shipped
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import train
from superedge_jax.core import sections
from superedge_jax.data import dataset
from superedge_jax.navigation import edge_model
from superedge_jax.navigation import records
from superedge_jax.navigation.resume import resumable_results, saved_result
from superedge_jax.planning import graph
from superedge_jax.planning import risk
from superedge_jax.rollout import collect as rollout_collect
from superedge_jax.rollout import config as rollout_config
from superedge_jax.rollout import env

# the SuperEdge planner's settings, the one place that sets them for every navigation program
# (experiments.navigate, nav_study, the campaign, the on-policy rounds): the winners of the
# comparisons in docs/results.md (navigation). risk_weight, block_threshold and hysteresis are
# NavigationConfig's swept ones (one value here), the rest are every SuperEdge planner's.
PLANNER = {
    "risk_weight": 20.0,
    "block_threshold": 0.5,
    "hysteresis": 0.2,
    "unobserved_p": 0.2,
    "search": "auto",  # "auto", prefetch -1: SPEED's settings of the backend
    "prefetch": -1,
    "settle_unobserved": True,
    "judgement": "none",
    "refuse_blocked": False,
    "judge_distance": -1.0,
    "commit_after": 0,
    "give_up_after": 4,  # a rollout that turned back 4 times ends as "no_route" (docs/results.md)
    "commit_hysteresis": 0.8,
}
# how the planner does its work by backend (the same plans wherever LazySP converges inside its
# max_rounds, tests/test_navigate.py; a replan cut off at max_rounds keeps its best path so far,
# which the work settings change: 13 of 32 rollouts of docs/results.md's seed 0 ended otherwise):
# on an accelerator the dense sweep and one batch of the edges nearest the robot, so that few
# sequential LazySP rounds remain; on a CPU, whose classifier work grows with every edge judged,
# A* and the lazy rounds alone (docs/benchmarks.md, planning)
SPEED = {
    "cpu": {"search": "astar", "prefetch": 0},
    "accelerator": {"search": "sweep", "prefetch": 256},
}


def backend_kind() -> str:
  return "cpu" if jax.default_backend() == "cpu" else "accelerator"


# NavigationConfig's planner fields that every SuperEdge planner of a study shares
SHARED_PLANNER_KEYS = (
    "unobserved_p",
    "search",
    "prefetch",
    "settle_unobserved",
    "judgement",
    "refuse_blocked",
    "judge_distance",
    "commit_after",
    "commit_hysteresis",
    "give_up_after",
)

# the settings only the SuperEdge planners' results depend on (left out of the naive one's key)
SUPEREDGE_KEYS = (
    "classifier",
    "cost_offset",
    "cost_scale",
    "risk_weight",
    "block_threshold",
    "hysteresis",
    *SHARED_PLANNER_KEYS,
    "fields",
)


TRACKED = 4  # robots of env chunk 0 whose paths the chunk record keeps (the paths figure)

# envs=0: this many rollouts per planner by backend (a 2-core CPU runs 32 in minutes)
DEFAULT_ENVS = {"cpu": 32, "accelerator": 1024}


def default_envs() -> int:
  return DEFAULT_ENVS[backend_kind()]


@dataclasses.dataclass(frozen=True)
class NavigationConfig:
  """One navigation study: which classifier, where, how many robots for how long."""

  # checkpoint folder or shipped name (classifier.shipped): a fall classifier (bce) or a cost
  # regression (mse); "" in the config: the shipped default
  classifier: str
  policy: str = ""  # locomotion policy .npz ("" = shipped; "zero": standing stand-in)
  terrain: str = "nav_test"  # the tiled held-out terrains (the end tiles are named)
  envs: int = 0  # 0: DEFAULT_ENVS of the backend (1,024 on an accelerator, 32 on a CPU)
  # search "auto" and prefetch -1 (the defaults): SPEED's settings of the backend
  replans: int = 60  # replan periods per rollout: the rollout budget
  # one SuperEdge planner per (weight, threshold, hysteresis): planning.risk.NavConfig's fields
  risk_weights: tuple = (PLANNER["risk_weight"],)
  # p above which an edge is blocked (one planner per value)
  block_thresholds: tuple = (PLANNER["block_threshold"],)
  # the last route's edges ahead cost 1 - h times theirs (one planner per value)
  hystereses: tuple = (PLANNER["hysteresis"],)
  # every SuperEdge planner's NavConfig fields of these names (see planning.risk)
  unobserved_p: float = PLANNER["unobserved_p"]
  search: str = PLANNER["search"]
  prefetch: int = PLANNER["prefetch"]
  settle_unobserved: bool = PLANNER["settle_unobserved"]
  judgement: str = PLANNER["judgement"]
  refuse_blocked: bool = PLANNER["refuse_blocked"]  # also ends such a rollout as "no_route"
  judge_distance: float = PLANNER["judge_distance"]
  # after this many turn-backs of a rollout its route is kept at commit_hysteresis (0: never)
  commit_after: int = PLANNER["commit_after"]
  # the hysteresis once committed (commit_after)
  commit_hysteresis: float = PLANNER["commit_hysteresis"]
  # after this many turn-backs the rollout ends as "no_route" (0: never)
  give_up_after: int = PLANNER["give_up_after"]
  cost_offset: float | None = None  # regression models only (default: from the training targets)
  cost_scale: float | None = None
  seed: int = 0  # navigation seed: terrains, starts and goals (the same for every planner)
  env_chunks: int = 1  # rollouts run in this many chunks (each resumed apart)
  # write each planner's and chunk's results here and take them back on a re-run
  resume_dir: str | None = None
  naive_from: tuple = ()  # other resume folders to take the naive planner's results from
  # a main-job run folder (or its config.json): its collection settings
  config_from: str | None = None
  examples_dir: str | None = None  # write each planner's labelled edges here, a dataset per planner
  naive: bool = True  # also run the naive planner (the baseline; not needed to collect)
  # the upper bounds, on the same rollouts: SuperEdge with a classifier trained on the terrain's
  # own heights (a main job's ``ceiling=True`` checkpoint, studies/all/privileged/checkpoints/<m>)
  # judging every edge on the terrain itself; and the hazard-map oracle, every edge whose ground
  # rises or drops by more than ``oracle_relief`` m blocked, known from the start (0: not run)
  privileged: str | None = None
  # > 0: the hazard-map oracle blocks edges crossing more relief than this, m
  oracle_relief: float = 0.0

  def validate(self) -> "NavigationConfig":
    """The config checked, with ``envs`` 0 resolved for the default backend."""
    if self.envs == 0:
      return dataclasses.replace(self, envs=default_envs()).validate()
    auto = {k: v for k, v in SPEED[backend_kind()].items() if getattr(self, k) in ("auto", -1)}
    if auto:  # the work settings of this backend
      return dataclasses.replace(self, **auto).validate()
    if self.envs < 0:
      raise ValueError(f"envs must be >= 1 (0: {DEFAULT_ENVS} by backend), got {self.envs}")
    if self.oracle_relief < 0:
      raise ValueError(f"oracle_relief must be >= 0 m (0: no oracle), got {self.oracle_relief}")
    if self.env_chunks < 1 or self.envs % self.env_chunks:
      raise ValueError(f"env_chunks={self.env_chunks} must be >= 1 and divide envs={self.envs}")
    for w in self.risk_weights:  # checked before the checkpoint is read
      for t in self.block_thresholds:
        for h in self.hystereses:
          self.nav_config(w, t, h, cost_scale=1.0)
    return self

  def nav_config(self, weight, threshold, hysteresis, **kw) -> risk.NavConfig:
    """The checked NavConfig of one SuperEdge planner of this study."""
    shared = {**{k: getattr(self, k) for k in SHARED_PLANNER_KEYS}, **kw}
    return risk.NavConfig(
        risk_weight=weight, block_threshold=threshold, hysteresis=hysteresis, **shared
    ).validate()

  def key(self) -> dict:
    """The settings every planner's results depend on, as saved beside them (flag names)."""
    c = {
        k: v
        for k, v in dataclasses.asdict(self).items()
        if k
        not in (
            "resume_dir",
            "risk_weights",
            "block_thresholds",
            "hystereses",
            *SHARED_PLANNER_KEYS,
            "naive",
            "config_from",
            "naive_from",
            "examples_dir",
            "privileged",
            "oracle_relief",
        )
    }
    return c


# the swept NavigationConfig fields and their config keys (comma lists in the config)
SWEEPS = {
    "risk_weight": "risk_weights",
    "block_threshold": "block_thresholds",
    "hysteresis": "hystereses",
}
PATHS = ("resume_dir", "config_from", "examples_dir", "privileged")  # "" in the config: None


def get_config() -> ml_collections.ConfigDict:
  """The config of ``experiments/navigate.py`` (``experiments/configs/navigate.py``), made from
  :class:`NavigationConfig`'s defaults, the one source: its fields, the swept ones under their
  single names as comma lists (``risk_weight="4,20"``), ``naive_from`` a comma list, the
  optional paths "" for none, the cost reading unset, and ``out``: a results JSON ("" none)."""
  d = NavigationConfig(classifier="")
  return sections.to_section(
      d,
      exclude=SWEEPS.values(),
      **{k: ",".join(f"{x:g}" for x in getattr(d, f)) for k, f in SWEEPS.items()},
      naive_from=",".join(d.naive_from),
      cost_offset=config_dict.placeholder(float),
      cost_scale=config_dict.placeholder(float),
      **{k: "" for k in PATHS},
      out="",  # a results JSON ("" none)
  )


def config_from_dict(c, where: str = "config", ignore=("out",), **given) -> "NavigationConfig":
  """The :class:`NavigationConfig` of a :func:`get_config`-shaped config or a program's
  navigation section (:func:`section`; named ``where`` in messages), checked: ``ignore``'s keys
  left out (the program's own ones), ``given`` fields set by the program (its classifier,
  resume folder, seed); one ValueError naming the key for an unknown key or a bad value. The
  one place a NavigationConfig is made from a config."""
  parse = {
      **{k: sections.comma_list(float, min_items=1) for k in SWEEPS},
      "naive_from": sections.comma_list(str),
      **{k: (lambda v: v or None) for k in PATHS},
  }
  d = {k: v for k, v in dict(c).items() if k not in given}
  cfg = sections.from_section(
      NavigationConfig,
      d,
      where,
      parse,
      ignore=ignore,
      rename=SWEEPS,
      **{"classifier": d.get("classifier") or "", **given},
  )
  if not cfg.classifier:
    if shipped.DEFAULT not in shipped.names():
      raise ValueError(
          f"{where}.classifier: a classifier checkpoint folder or a shipped classifier's name is "
          f"required (this install ships {shipped.names() or 'none'})"
      )
    cfg = dataclasses.replace(cfg, classifier=shipped.DEFAULT)
  return cfg.validate()


def section(drop=(), **changes) -> ml_collections.ConfigDict:
  """A research program's navigation section: navigate's keys (:func:`get_config`, one default
  each) but ``drop`` (those the program sets itself: they cannot be set here), with
  ``changes``, the program's own keys among them; :func:`config_from_dict` reads it back."""
  c = get_config().to_dict()
  for k in drop:
    del c[k]
  c.update(changes)
  return ml_collections.ConfigDict(c)


def planner_names(weights, thresholds, hystereses=(0.0,)) -> dict:
  """{name: (weight, threshold, hysteresis)}: superedge[_w<weight>][_b<threshold>][_h<hysteresis>],
  each suffix where its setting is swept."""
  return {
      "superedge"
      + (f"_w{w:g}" if len(weights) > 1 else "")
      + (f"_b{t:g}" if len(thresholds) > 1 else "")
      + (f"_h{h:g}" if len(hystereses) > 1 else ""): (w, t, h)
      for w in weights
      for t in thresholds
      for h in hystereses
  }


def cost_reading(checkpoint, loss: str, offset, scale):
  """(cost_offset, cost_scale) for NavConfig: (0, 0) for a classifier (whose values must then
  be unset), else the given values or the defaults from the regression's training targets."""
  if loss != "mse":
    if offset is not None or scale is not None:
      raise ValueError(
          f"cost_offset / cost_scale are for regression checkpoints; {checkpoint} is a {loss!r} "
          f"classifier"
      )
    return 0.0, 0.0
  q = json.loads((shipped.resolve(checkpoint) / classifier_checkpoints.CONFIG_FILE).read_text())[
      "extra"
  ].get("target_quantiles")
  if q is None and (offset is None or scale is None):
    raise ValueError(
        f"{checkpoint} holds no training-target quantiles (the 'target_quantiles' field of its "
        f"config.json 'extra'): retrain it with experiments.train_classifier, or give cost_offset "
        f"and cost_scale"
    )
  offset = q["q50"] if offset is None else offset
  scale = q["q90"] - q["q50"] if scale is None else scale
  if not scale > 0:
    raise ValueError(
        f"cost_scale must be > 0, got {scale} (from {checkpoint}'s training targets: {q})"
    )
  return float(offset), float(scale)


def run_collect_config(path) -> rollout_collect.CollectConfig:
  """The collection config of a main-job run (its ``config.json``, or the run folder), or the
  defaults when ``path`` is None."""
  if path is None:
    return rollout_collect.CollectConfig()
  f = Path(path) / "config.json" if Path(path).is_dir() else Path(path)
  if not f.exists():
    raise FileNotFoundError(f"config_from: {f} does not exist")
  try:
    c = json.loads(f.read_text())
  except json.JSONDecodeError as e:
    raise ValueError(f"config_from: {f} is not JSON ({e})") from e
  if "collect" not in c:
    raise ValueError(f"config_from: {f} has no 'collect' section (not a main-job config.json)")
  return rollout_collect.config_from_dict(c)  # reads the collection sections only


def same_inputs(given, own, where: str) -> None:
  """One ValueError naming the first input setting (``rollout.config.input_differences``) in
  which the collection config ``given`` differs from ``own``."""
  for key, a, b in rollout_config.input_differences(given, own)[:1]:
    raise ValueError(
        f"config_from: {key} is {a!r} there and {b!r} in {where}'s own collection settings (the "
        f"classifier's input is built from them); drop config_from or name the run it came from"
    )


def collect_config(
    cfg: NavigationConfig, own: rollout_collect.CollectConfig | None = None
) -> rollout_collect.CollectConfig:
  """The navigation's collection config: the ``config_from`` run's (which must build the
  classifier's input as ``own``, its checkpoint's settings, where given), else ``own``, else
  the defaults; one chunk of ``replans`` replan periods per env chunk, each rollout given the
  whole chunk (``replans`` times the run's own replan period)."""
  if cfg.config_from is None:
    base = own or rollout_collect.CollectConfig()
  else:
    base = run_collect_config(cfg.config_from)
    if own is not None:
      same_inputs(base, own, f"classifier {cfg.classifier}")
  return dataclasses.replace(
      base,
      num_envs=cfg.envs // cfg.env_chunks,
      terrain=cfg.terrain,
      route_records=True,  # the turn-back causes (navigation.records)
      replans_per_chunk=cfg.replans,
      rollout_timeout_s=cfg.replans * rollout_collect.replan_period_s(base),
  )


def plan_time(col, state, params=None) -> float:
  """Warm wall-clock of one replan of all envs of a collector (its planner with ``params``,
  jitted and vmapped)."""
  g = col.graph

  def one(s, prm):
    xy = s.data.qpos[:2]
    p, _, _ = col.env.planner(
        g,
        s.memory,
        xy,
        s.data.qpos[2],
        graph.nearest_node(g, xy),
        s.goal,
        col.cfg.max_path_len,
        None,
        prm,
        None,
        col.env.terrain_of(s),
    )
    return p.cost

  f = jax.jit(jax.vmap(one, in_axes=(0, None)))
  jax.block_until_ready(f(state, params))
  t0 = time.perf_counter()
  jax.block_until_ready(f(state, params))
  return time.perf_counter() - t0


@functools.lru_cache(maxsize=8)
def superedge_planner_of(tcfg: train.TrainConfig, edges, nav: risk.NavConfig):
  """SuperEdge's planner for every checkpoint of classifier config ``tcfg``: one function per
  (config, edge config, nav config) in a process, so that ``rollout.collect.make_collector``
  finds its compiled program again; the checkpoint's weights are the collector's
  ``planner_params``."""
  return risk.superedge_planner(edge_model.apply_edge_model(tcfg), edges, nav)


_RULES = {}


def rule_planner_of(model, edges, nav: risk.NavConfig):
  """SuperEdge's planner with a rule ``model`` (no parameters), one per (rule, edge config, nav
  config) in a process."""
  key = (id(model.apply), edges, nav)
  if key not in _RULES:
    _RULES[key] = (model, risk.superedge_planner(model, edges, nav))
  return _RULES[key][1]


def shared_collector(
    policy, collect: rollout_collect.CollectConfig, model=None, nav=None, tcfg=None
) -> rollout_collect.Collector:
  """The collector of these settings: the naive planner's (``model`` None) or SuperEdge's with
  ``model``'s weights, ``nav`` and its classifier config ``tcfg``. Its ``run_chunk_with(key,
  params)`` takes each checkpoint's parameters as data, and ``make_collector`` keeps the
  programs of the last few settings, so every checkpoint of one config runs through one
  compiled program."""
  if model is None:
    return rollout_collect.make_collector(policy, collect, planner=env.naive_planner)
  if tcfg is None:  # a rule (the oracle's): its planner once per process and settings
    return rollout_collect.make_collector(
        policy, collect, planner=rule_planner_of(model, collect.edges, nav)
    )
  return rollout_collect.make_collector(
      policy,
      collect,
      planner=superedge_planner_of(tcfg, collect.edges, nav),
      planner_params=model.params,
  )


@contextlib.contextmanager
def heartbeat(log, what: str, t0: float, eta, every_s: float):
  """While the block runs, ``log`` a line every ``every_s`` seconds (0: never): ``what``, the
  seconds since ``t0``, and ``eta()``'s seconds left of the run (None: not known yet)."""
  stop = threading.Event()

  def beat():
    while not stop.wait(every_s):
      left = eta()
      rest = f"about {left / 60:.0f} min left" if left else "time left known after the first chunk"
      log(f"{what}: compiling or running, {time.perf_counter() - t0:.0f} s so far; {rest}")

  thread = threading.Thread(target=beat, daemon=True) if every_s > 0 else None
  if thread:
    thread.start()
  try:
    yield
  finally:
    stop.set()


class NavigationRun:
  """The planners of one study and how each piece of it is named, keyed and resumed."""

  def __init__(
      self,
      cfg: NavigationConfig,
      policy,
      log=print,
      before_chunk=None,
      time_planner=True,
      progress_s: float = 30.0,
  ):
    """``before_chunk(name)`` is called before each env chunk that is run (not resumed), and may
    raise to stop the run there; ``time_planner`` false leaves the planning time out (else a
    planner whose chunks were all resumed runs one more chunk to time it)."""
    self.cfg, self.policy, self.log = cfg.validate(), policy, log
    self.before_chunk, self.time_planner = before_chunk, time_planner
    self.walls, self.progress_s = [], progress_s  # the chunks' wall times so far, for the ETA
    model, self.tcfg = edge_model.load_edge_model(cfg.classifier)
    run_cfg = shipped.run_config(shipped.resolve(cfg.classifier))
    if self.cfg.config_from is None and run_cfg is not None:  # a shipped classifier's own run
      self.cfg = dataclasses.replace(self.cfg, config_from=str(run_cfg))
    offset, scale = cost_reading(cfg.classifier, self.tcfg.loss, cfg.cost_offset, cfg.cost_scale)
    self.cfg = dataclasses.replace(self.cfg, cost_offset=offset, cost_scale=scale)
    self.collect = collect_config(self.cfg, shipped.collection_of(cfg.classifier))
    self.planners = {"naive": {}} if cfg.naive else {}
    for name, (w, t, h) in planner_names(
        cfg.risk_weights, cfg.block_thresholds, cfg.hystereses
    ).items():
      nav = self.cfg.nav_config(w, t, h, cost_scale=scale, cost_offset=offset)
      self.planners[name] = {"edge_model": model, "nav": nav, "tcfg": self.tcfg}
    # the bounds: every edge judged at once on the terrain itself, at the first planner's weights
    w, t, h = (cfg.risk_weights[0], cfg.block_thresholds[0], cfg.hystereses[0])
    bound = dict(fields="terrain", prefetch=1 << 20, settle_unobserved=True)
    if cfg.privileged:
      pm, ptcfg = edge_model.load_edge_model(cfg.privileged)
      if ptcfg.loss == "mse":
        raise ValueError(
            f"privileged: {cfg.privileged} is a regression; a fall classifier is needed"
        )
      nav = self.cfg.nav_config(w, t, h, **bound)
      self.planners["privileged"] = {"edge_model": pm, "nav": nav, "tcfg": ptcfg}
    if cfg.oracle_relief > 0:
      nav = self.cfg.nav_config(w, t, h, **bound)
      model_o = risk.hazard_edge_model(cfg.oracle_relief)
      self.planners["oracle"] = {"edge_model": model_o, "nav": nav, "tcfg": None}
    self.collect_key = json.loads(json.dumps(dataclasses.asdict(self.collect), default=str))
    self.total_chunks = len(self.planners) * self.cfg.env_chunks
    self.key = jax.random.key(cfg.seed)

  def planner_of(
      self, name
  ):  # "<planner>" or "<planner>.<env chunk>" (names may hold dots: superedge_b0.5)
    return name if name in self.planners else name.rsplit(".", 1)[0]

  def same(self, name) -> dict:
    """What a piece's results depend on: the collection settings, not the folder they came from."""
    c = {**self.cfg.key(), "collect": self.collect_key}
    planner = self.planner_of(name)
    if (
        planner == "naive"
    ):  # the same with any classifier: its result can be copied between resume folders
      for k in SUPEREDGE_KEYS:
        c.pop(k, None)
    else:
      nav = self.planners[planner]["nav"]
      c.update(risk_weight=nav.risk_weight, block_threshold=nav.block_threshold)
      c["hysteresis"] = nav.hysteresis
      c.update({k: getattr(nav, k) for k in SHARED_PLANNER_KEYS + ("prefetch", "fields")})
      if planner == "privileged":
        c["classifier"] = self.cfg.privileged
      elif planner == "oracle":
        c["classifier"] = f"hazard relief {self.cfg.oracle_relief:g} m"
    return c

  def is_naive(self, name):
    return self.planner_of(name) == "naive"

  def chunks_of(self, name):  # the env chunks a record covers
    return range(self.cfg.env_chunks) if name in self.planners else [int(name.rsplit(".", 1)[1])]

  def example_file(self, planner, i):
    return dataset.chunk_file(Path(self.cfg.examples_dir) / planner, i)

  def has_examples(
      self, name
  ):  # a record is taken only with its examples, where they are asked for
    return not self.cfg.examples_dir or all(
        self.example_file(self.planner_of(name), i).exists() for i in self.chunks_of(name)
    )

  def adopt_examples(self, name, other) -> bool:
    """A record taken from resume folder ``other``: copy its examples from where its own run
    wrote them (named in its env chunk records)."""
    for i in self.chunks_of(name):
      dst = self.example_file(self.planner_of(name), i)
      if dst.exists():
        continue
      part = other / f"{self.planner_of(name)}.{i}.json"
      if not part.exists():
        return False
      rec, saved = saved_result(part, part.stem)
      src = rec.get("examples")
      if saved != self.same(part.stem) or not src or not Path(src).exists():
        return False
      dst.parent.mkdir(parents=True, exist_ok=True)
      shutil.copyfile(src, f"{dst}.tmp")
      os.replace(f"{dst}.tmp", dst)
      self.log(f"{name}: examples of env chunk {i} copied from {src}")
    return True

  def resumed(self, names, run) -> dict:
    return resumable_results(
        names,
        run,
        self.cfg.resume_dir,
        self.same,
        self.cfg.naive_from,
        self.is_naive,
        log=self.log,
        complete=self.has_examples,
        adopt=self.adopt_examples if self.cfg.examples_dir else None,
    )

  def eta_s(self):
    """Seconds left of the whole run, from the mean time of the chunks run so far (None before
    the first has ended); a planner's first chunk also compiles, so this errs long."""
    if not self.walls:
      return None
    return (self.total_chunks - len(self.walls)) * sum(self.walls) / len(self.walls)

  def run_chunk(self, col, name, c, last) -> dict:
    """Env chunk ``c`` of planner ``name``: its own keys (the same for every planner). While it
    compiles and runs, a line every ``progress_s`` seconds says how long it has taken and about
    how long the run has left."""
    if self.before_chunk is not None:
      self.before_chunk(f"{name}.{c}")
    t0 = time.perf_counter()
    ck = self.key if self.cfg.env_chunks == 1 else jax.random.fold_in(self.key, c)
    what = f"{name} env chunk {c + 1}/{self.cfg.env_chunks}"
    with heartbeat(self.log, what, t0, self.eta_s, self.progress_s):
      edges, samples, rolls, last["state"] = jax.block_until_ready(
          col.run_chunk_with(ck, self.params_of(name))
      )
    self.walls.append(time.perf_counter() - t0)
    rec = records.chunk_record(
        edges,
        rolls,
        records.end_tiles(col.dist, ck, samples),
        samples,
        records.goal_tiles(col.dist, ck, rolls),
    )
    if c == 0:  # the first few robots' paths, for the paths figure
      rec.update(records.tracks(samples, rolls, last["state"], TRACKED))
    if self.cfg.examples_dir:
      rollout_collect.save_labelled(
          col, Path(self.cfg.examples_dir) / name, c, edges, samples, rolls
      )
      rec["examples"] = str(self.example_file(name, c).resolve())
    rec["wall_s"] = time.perf_counter() - t0
    left = self.eta_s()
    self.log(f"{what}: {rec['wall_s']:.1f} s; about {left / 60:.1f} min left of the run")
    return rec

  def params_of(self, name):
    """The planner data of planner ``name`` (or one of its env chunks): the classifier's bundle, or None."""
    kw = self.planners[self.planner_of(name)]
    return kw["edge_model"].params if kw else None

  def run_planner(self, name) -> dict:
    kw = self.planners[name]
    # a planner that refuses routes over blocked edges or gives up ends such a rollout as "no_route"
    collect = (
        dataclasses.replace(self.collect, end_without_route=True)
        if kw and (kw["nav"].refuse_blocked or kw["nav"].give_up_after > 0)
        else self.collect
    )
    col = (
        shared_collector(self.policy, collect, kw["edge_model"], kw["nav"], kw["tcfg"])
        if kw
        else shared_collector(self.policy, collect)
    )
    last = {}
    parts = self.resumed(
        [f"{name}.{c}" for c in range(self.cfg.env_chunks)],
        lambda part: self.run_chunk(col, name, int(part.rsplit(".", 1)[1]), last),
    )
    r = records.summarize(list(parts.values()), col.graph.num_edges)
    r["wall_s_incl_compile"] = sum(p["wall_s"] for p in parts.values())
    if self.time_planner:
      if (
          "state" not in last
      ):  # every chunk was resumed: one more to time the planner on real states
        _, _, _, last["state"] = col.run_chunk_with(self.key, self.params_of(name))
      r["planning_s_per_replan_all_envs"] = plan_time(col, last["state"], self.params_of(name))
      r["planning_envs"] = (
          self.collect.num_envs
      )  # the envs of one chunk: the batch the planning time is for
    self.log(summary_line(name, r))
    return r

  def paths_figure(self, path) -> bool:
    """The top-down figure of env chunk 0's first robots (see ``figures.paths_figure``) from
    the chunk records in ``resume_dir``; False where there are none (no resume_dir)."""
    from superedge_jax.navigation import figures
    from superedge_jax.planning import graph as planning_graph
    from superedge_jax.sim import terrain as sim_terrain

    if not self.cfg.resume_dir:
      return False
    found = {}
    for name in self.planners:
      f = Path(self.cfg.resume_dir) / f"{name}.0.json"
      if f.exists():
        rec = json.loads(f.read_text()).get("result", {})
        if "tracks" in rec:
          found[name] = rec["tracks"]
    if not found:
      return False
    n = max(len(t) for t in found.values())
    ck = self.key if self.cfg.env_chunks == 1 else jax.random.fold_in(self.key, 0)
    keys = rollout_collect.first_terrain_keys(ck, self.collect.num_envs)[:n]
    dist = sim_terrain.load_distribution(self.cfg.terrain)
    hfs = [sim_terrain.sample_terrain(k, dist).heightfield for k in keys]
    g = planning_graph.build_graph(tuple(dist.size), self.collect.graph)
    title = f"{self.cfg.terrain}, seed {self.cfg.seed}: env chunk 0's first {n} robots"
    figures.paths_figure(found, hfs, g, self.planners, path, title=title)
    return True

  def run(self) -> dict:
    """{planner: summary}, naive first; every piece resumed where it was written."""
    return self.resumed(list(self.planners), self.run_planner)


def navigate(cfg: NavigationConfig, policy, log=print) -> dict:
  """{planner: summary} of one navigation study (see the module doc)."""
  return NavigationRun(cfg, policy, log).run()


def run_and_write(c, policy, device: dict, log=print) -> dict:
  """The study of a :func:`get_config` config: {planner: summary}, and where ``c.out`` is set,
  the results JSON there (``device``, the config with the cost reading used, the results)
  with the navigation figure beside it (``.png``). ``c.out`` is checked before any work (a
  file path in a writable folder); without a ``resume_dir``, each planner's results are kept
  as they are made in ``<out without .json>_planners/``, so a failure after a planner keeps it."""
  cfg = config_from_dict(c)
  if c.out:
    out = Path(c.out)
    if out.is_dir():
      raise IsADirectoryError(f"config.out={c.out} is a folder: give the results JSON's file path")
    out.parent.mkdir(parents=True, exist_ok=True)  # a parent that is a file: NotADirectoryError
    if not os.access(out.parent, os.W_OK):
      raise PermissionError(f"config.out={c.out}: its folder {out.parent} is not writable")
    if cfg.resume_dir is None:
      cfg = dataclasses.replace(cfg, resume_dir=str(out.with_suffix("")) + "_planners")
      log(f"each planner's results kept in {cfg.resume_dir} (config.resume_dir)")
  run = NavigationRun(cfg, policy, log=log)
  rows = run.run()
  for line in fall_lines(rows):
    log(line)
  if c.out:
    from superedge_jax.core.files import write_json
    from superedge_jax.navigation import figures

    saved = {**c.to_dict(), "cost_offset": run.cfg.cost_offset, "cost_scale": run.cfg.cost_scale}
    write_json(c.out, {"device": device, "config": saved, "results": rows})
    fig = Path(c.out).with_suffix(".png")
    figures.navigation_figure(
        rows,
        fig,
        title=f"{c.terrain}: {run.cfg.envs} rollouts, {run.collect.rollout_timeout_s:g} s each",
    )
    log(f"navigation figure: {fig}")
    paths = Path(c.out).with_name(Path(c.out).stem + "_paths.png")
    if run.paths_figure(paths):
      log(f"paths figure: {paths}")
  return rows


def summary_line(name: str, r: dict) -> str:
  """One planner's summary as one short line (the whole of it is in the results JSON)."""
  route = r.get("route", {}).get("still_walking", {})
  tb = route.get("turn_backs")
  return (
      f"{name}: {r['rollouts']} rollouts, success {r['success_rate']:.3f}, falls "
      f"{r['fall_rate']:.3f}, stuck {r['stuck_rate']:.3f}, still walking "
      f"{r['timeout_or_running_rate']:.3f}, no route {r.get('no_route_rate', 0.0):.3f}"
      + (f", turn-backs of those still walking {tb:.1f}" if tb is not None else "")
      + (
          f", one replan of {r['planning_envs']} envs {r['planning_s_per_replan_all_envs'] * 1e3:.1f} ms"
          if "planning_s_per_replan_all_envs" in r
          else ""
      )
  )


def fall_lines(rows) -> list:
  """One line per SuperEdge planner: its fall and success rates against the naive planner's
  (none where the naive planner was not run: ``naive=False``)."""
  if "naive" not in rows:
    return []
  n, lines = rows["naive"], []
  for name, s in rows.items():
    if name == "naive":
      continue
    ratio = f"x{s['fall_rate'] / n['fall_rate']:.2f}" if n["fall_rate"] > 0 else "(naive: no falls)"
    lines.append(
        f"{name}: fall rate {n['fall_rate']:.3f} -> {s['fall_rate']:.3f} {ratio}, "
        f"success {n['success_rate']:.2f} -> {s['success_rate']:.2f}"
    )
  return lines
