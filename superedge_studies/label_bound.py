"""The label-noise bound of the edge classifier, measured by replaying plans.

In: a config (:func:`get_config`; ``experiments/label_bound.py`` is its entry point): the
collection settings (a main-job run folder's, or a preset's) and the terrain to sample on
(the run's test terrain), the replay settings, and optionally the run's classifiers and
those of a privileged run (trained on the terrain's own heights). Out, in ``config.out``:
``round_<i>.npz`` per round (resumable: a round on disk is not run again) and
``bound.json``: the Bayes bound (plug-in and leave-one-out, ``classifier.bound``) overall and
by look-ahead, and each classifier's AUC against the same replayed labels on the same edges.
With ``config.out`` the run's own ``bound`` folder, the run's ``report.md`` is rewritten with
the bound's table beside its ceiling table.

A round draws ``envs`` fresh rollouts on the terrain, walks them ``warmup`` replan periods
with the collection's loop (naive planner, sensors into memory), then plans once more and
replays each env's plan ``replay.replays`` times on the dataset's own terms
(``rollout.replay``: the rest of the rollout under the collection's loop, timeout and stuck
rule, no physics randomisation in either, each replay labelled by the collection's labeller).
Replay 0 is the collection's own run from that state, so its labels are the dataset's; the
agreement of the other replays with it says how often a dataset label would come out the same.
An edge counts where at least two replays keep it (the dataset's filter); the bound, the
look-ahead prior and the classifiers are scored per label (corridor, blame) on those edges.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from superedge_jax.classifier import bound
from superedge_jax.core import sections
from superedge_jax.classifier.checkpoints import load_classifier
from superedge_jax.data.batch import unlabelled_batch
from superedge_jax.core.files import write_json
from superedge_jax.navigation.study import run_collect_config
from superedge_jax.pipeline import presets, report
from superedge_jax.pipeline.study import config_changes
from superedge_jax.rollout import collect
from superedge_jax.rollout import replay
from superedge_jax.sim.locomotion import load_policy

PRESETS = ("tiny", "cpu", "gpu")
FIELDS = (
    "heights",
    "counts",
    "heights_true",
    "lookahead",
    "distance",
    "corridor",
    "blame",
    "kept",
    "n_samples",
)
LABELS = (
    "corridor",
    "blame",
)  # the replayed labels; the dataset's train.label "failure" is "corridor"


def get_config(preset: str = "cpu") -> ml_collections.ConfigDict:
  """``tiny`` (the test suite), ``cpu`` (a 2-core measurement) or ``gpu`` (one GPU)."""
  if preset not in PRESETS:
    raise ValueError(f"config.preset: unknown label_bound preset {preset!r}; known: {PRESETS}")
  c = ml_collections.ConfigDict()
  c.preset = preset
  c.run = ""  # a main-job run folder: its collection settings, test terrain, classifiers
  c.privileged_run = ""  # a run trained on the terrain's own heights (train.heights='true'), or ""
  c.models = "cnn"  # checkpoints <run>/studies/all/checkpoints/<model>
  # "" = <run>/bound (the run's report then shows the bound), or runs/label_bound_<preset>
  c.out = ""
  c.seed = 0
  c.policy = ""
  c.envs = {"tiny": 2, "cpu": 16, "gpu": 2048}[preset]
  c.warmups = {"tiny": "1", "cpu": "2,5,8", "gpu": "1,3,6,10"}[preset]  # one round per entry
  c.replay = sections.to_section(replay.ReplayConfig())
  p = presets.get_config({"tiny": "tiny", "cpu": "cpu_demo", "gpu": "gpu"}[preset])
  c.collection = ml_collections.ConfigDict({k: p[k] for k in presets.collect_sections()})
  c.test_terrain = p.test_terrain
  c.replay.replays = {"tiny": 2, "cpu": 4, "gpu": 8}[preset]
  return c


def validate(c):
  """``(collect config on the test terrain, warmups, replay config)`` or one ValueError naming the key."""
  if c.run:
    ccfg = run_collect_config(c.run)
    terrain = json.loads((Path(c.run) / "config.json").read_text()).get(
        "test_terrain", ccfg.terrain
    )
  else:
    ccfg = collect.config_from_dict(c.collection)
    terrain = c.test_terrain
  try:
    warmups = [int(w) for w in str(c.warmups).split(",")]
  except ValueError:
    raise ValueError(
        f"config.warmups={c.warmups!r} must be a comma list of integers >= 0"
    ) from None
  if not warmups or min(warmups) < 0:
    raise ValueError(f"config.warmups={c.warmups!r} must be a comma list of integers >= 0")
  if int(c.envs) < 1:
    raise ValueError(f"config.envs must be >= 1, got {c.envs}")
  if c.privileged_run and not c.run:
    raise ValueError(
        "config.privileged_run needs config.run (the observed classifiers to compare with)"
    )
  ccfg = dataclasses.replace(ccfg, terrain=terrain, num_envs=int(c.envs))
  rcfg = sections.from_section(replay.ReplayConfig, c.replay, "config.replay").validate()
  return ccfg, warmups, rcfg


def make_round(env, rcfg: replay.ReplayConfig, periods: int):
  """A jitted ``(key, warmup) -> (EdgeRecord (envs, K), labels (envs, K, M))``; ``warmup``
  (replan periods before the plan) is traced, so every round shares one program."""

  @jax.jit
  def one_round(key, warmup):
    k_reset, k_rep = jax.random.split(key)
    s, _ = jax.vmap(env.reset, (0, None))(jax.random.split(k_reset, env.cfg.num_envs), 0)
    return replay.replay_round(env, s, k_rep, rcfg, periods, warmup)

  return one_round


def round_arrays(rec, labels) -> dict:
  """The valid look-ahead edges of one round, flattened: their height fields and, per replay,
  their labels."""
  ok = np.asarray(rec.valid).reshape(-1)
  flat = lambda x: np.asarray(x).reshape((-1,) + np.asarray(x).shape[2:])[ok]
  return {
      "heights": flat(rec.heights),
      "counts": flat(rec.counts),
      "heights_true": flat(rec.heights_true),
      "lookahead": flat(rec.lookahead),
      "distance": flat(rec.distance),
      **{k: flat(v) for k, v in labels.items()},
  }


def agreement(labels, kept) -> dict:
  """How the other replays' labels agree with replay 0's (the dataset's), on the edges both
  keep: ``same`` (share of equal labels), ``positive`` (a dataset positive is positive again)
  and ``negative``, each the mean over replays 1..M-1; ``kept_same``: the share of edges both
  keep or both drop."""
  y, k = np.asarray(labels, bool), np.asarray(kept, bool)
  rows = []
  for m in range(1, y.shape[1]):
    both = k[:, 0] & k[:, m]
    same = (y[:, 0] == y[:, m]) & both
    rows.append(
        [
            same.sum() / max(both.sum(), 1),
            (same & y[:, 0]).sum() / max((both & y[:, 0]).sum(), 1),
            (same & ~y[:, 0]).sum() / max((both & ~y[:, 0]).sum(), 1),
            np.mean(k[:, 0] == k[:, m]),
        ]
    )
  r = np.mean(rows, axis=0) if rows else [None] * 4
  return {
      "same": float(r[0]),
      "positive": float(r[1]),
      "negative": float(r[2]),
      "kept_same": float(r[3]),
      "dataset_positives": int(np.sum(y[:, 0] & k[:, 0])),
  }


def _scores(path, d, heights):
  predict, _, _ = load_classifier(path)
  h = d["heights_true"] if heights == "true" else d["heights"]
  c = np.ones_like(d["counts"]) if heights == "true" else d["counts"]
  return np.asarray(predict(unlabelled_batch(h, c, d["distance"], d["lookahead"])))


def checkpoint_folders(c) -> dict:
  """``{"observed": folder, "privileged": folder}`` of the checkpoints to score: ``config.run``'s
  ``studies/all/checkpoints``, and ``config.privileged_run``'s, or, without one, the run's own
  ceiling models (``studies/all/privileged/checkpoints``, a main job with ``ceiling=True``)."""
  out = {}
  if c.run:
    out["observed"] = Path(c.run) / "studies" / "all" / "checkpoints"
    own = Path(c.run) / "studies" / "all" / "privileged" / "checkpoints"
    if c.privileged_run:
      out["privileged"] = Path(c.privileged_run) / "studies" / "all" / "checkpoints"
    elif own.exists():
      out["privileged"] = own
  return out


def _by_lookahead(d, fn) -> dict:
  """``fn(selection)`` over all edges and per look-ahead index; None where undefined."""
  out = {}
  for name, sel in [("all", np.ones(len(d["lookahead"]), bool))] + [
      (int(k), d["lookahead"] == k) for k in np.unique(d["lookahead"])
  ]:
    try:
      out[name] = fn(sel)
    except ValueError:
      out[name] = None
  return out


def classifier_figures(c, d, label: str) -> dict:
  """Each classifier's AUC against the replayed ``label`` (mean over replays, on the edges each
  keeps), overall and by look-ahead."""
  out = {}
  for kind, folder in checkpoint_folders(c).items():
    for m in [x for x in str(c.models).split(",") if x]:
      s = _scores(folder / m, d, "true" if kind == "privileged" else "observed")
      out[f"{kind}/{m}"] = _by_lookahead(
          d, lambda sel: bound.sampled_auc(d[label][sel], s[sel], d["kept"][sel])
      )
  return out


def label_figures(c, d, label: str) -> dict:
  """The bound of one replayed label, the look-ahead prior and the classifiers beside it."""
  res = bound.bound_summary(d[label], d["lookahead"], d["kept"])
  res["lookahead_prior"] = _by_lookahead(
      d, lambda sel: bound.lookahead_auc(d[label][sel], d["lookahead"][sel], d["kept"][sel])
  )
  res["agreement"] = agreement(d[label], d["kept"])
  res["classifiers"] = classifier_figures(c, d, label)
  return res


def check_settings(out: Path, ccfg, warmups, rcfg, c) -> None:
  """Writes the settings the rounds depend on (``settings.json``), or, where rounds were
  written before, refuses to add rounds under other settings (one ValueError naming the keys)."""
  now = json.loads(
      json.dumps(
          {
              "collect": dataclasses.asdict(ccfg),
              "replay": dataclasses.asdict(rcfg),
              "seed": int(c.seed),
              "policy": c.policy,
          },
          default=str,
      )
  )
  f = out / "settings.json"
  if f.exists():
    bad = config_changes(json.loads(f.read_text()), now)
    if bad:
      raise ValueError(
          f"{out} holds rounds of other settings ({', '.join(k for k, _, _ in bad)} differ); "
          f"give another config.out or the same settings"
      )
    return
  write_json(f, now)


def out_dir(c) -> Path:
  """``config.out``, or by default the run's ``bound`` folder (``runs/label_bound_<preset>`` without a run)."""
  if c.out:
    return Path(c.out)
  return Path(c.run) / "bound" if c.run else Path(f"runs/label_bound_{c.preset}")


def run(c, policy=None, log=print, before_round=None) -> dict:
  """Every round not yet on disk, then ``bound.json``; returns its contents. ``before_round(i)``
  is called before each round that is run (not resumed), and may raise to stop the run there."""
  ccfg, warmups, rcfg = validate(c)
  out = out_dir(c)
  out.mkdir(parents=True, exist_ok=True)
  check_settings(out, ccfg, warmups, rcfg, c)
  col = one_round = None
  for i, w in enumerate(warmups):
    f = out / f"round_{i:03d}.npz"
    if f.exists():
      continue
    if before_round is not None:
      before_round(i)
    if col is None:
      if policy is None:
        policy, _ = load_policy(c.policy or None)
      col = collect.make_collector(policy, ccfg)
      periods = int(rcfg.periods) or replay.periods_to_timeout(col.env, min(warmups))
      one_round = make_round(col.env, rcfg, periods)
    t0 = time.perf_counter()
    arrs = round_arrays(
        *one_round(jax.random.fold_in(jax.random.key(int(c.seed)), i), jnp.int32(w))
    )
    np.savez(out / f"round_{i:03d}.tmp.npz", **arrs)
    (out / f"round_{i:03d}.tmp.npz").replace(f)
    log(
        f"round {i} (warm-up {w} replans): {len(arrs['lookahead'])} edges, dataset failure rate "
        f"{arrs['corridor'][:, 0][arrs['kept'][:, 0]].mean() if arrs['kept'][:, 0].any() else float('nan'):.3f}, "
        f"{time.perf_counter() - t0:.1f} s"
    )
  parts = [dict(np.load(out / f"round_{i:03d}.npz")) for i in range(len(warmups))]
  d = {k: np.concatenate([p[k] for p in parts]) for k in FIELDS}
  planned = len(d["lookahead"])
  two = d["kept"].sum(1) >= 2
  d = {k: v[two] for k, v in d.items()}
  res = {
      "config": c.to_dict(),
      "edges_planned": planned,
      "edges": int(two.sum()),
      "replays": int(rcfg.replays),
      "labels": {lab: label_figures(c, d, lab) for lab in LABELS},
  }
  write_json(out / "bound.json", res)
  run_dir = Path(c.run) if c.run else None
  if (
      run_dir is not None
      and out.resolve() == (run_dir / "bound").resolve()
      and (run_dir / "metrics.json").exists()
  ):
    report.write_report(
        run_dir, json.loads((run_dir / "metrics.json").read_text())
    )  # gains the bound's table
    log(f"label_bound: {run_dir / 'report.md'} rewritten with the bound")
  return res
