"""Training the locomotion policy with Brax PPO, resumable from its own orbax checkpoints.

``train_policy(config, workdir)`` runs ``brax.training.agents.ppo.train`` on
:class:`AnymalJoystick` with per-env terrains, friction and mass. Brax writes a checkpoint
(orbax, step-numbered folder) at every evaluation; a later call with the same workdir
restores the newest one and trains only the remaining steps, so a long training can run as
several runs of under ten minutes; ``config.time_budget_s`` ends a run cleanly at the first
evaluation (checkpoint written) after that many seconds. Training uses the scene with
``body_collision=config.body_collision`` (default False: feet-only contacts, see
:mod:`superedge_jax.sim.scene.anymal_c` for why that does not change the dynamics before a
fall). Writes ``learning_curve.csv`` / ``.png``,
``training.json`` (wall-clock, steps/s, device) and the exported ``policy.npz`` (the policy
network and the "state" part of the observation normaliser: the privileged critic stays behind).
"""

from __future__ import annotations

import csv
import functools
import json
import time
from pathlib import Path

import jax

from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain
from superedge_jax.sim.locomotion import env as locomotion_env
from superedge_jax.sim.locomotion import policy_io


def ensure_brax_compat():
  """brax 0.14's PPO calls ``jax.device_put_replicated``, removed from jax's public API in
  0.10; the implementation still lives in ``jax._src.api``. Called by ``train_policy`` only."""
  if not hasattr(jax, "device_put_replicated"):
    from jax._src import api

    jax.device_put_replicated = api.device_put_replicated


def latest_checkpoint(ckpt_dir: Path):
  """(folder, total steps) of the newest checkpoint. Brax numbers a run's checkpoints from 0,
  so each run writes into ``run_<steps done before it>/`` and totals are offset + step."""
  best = (None, 0)
  if not ckpt_dir.exists():
    return best
  for run in ckpt_dir.glob("run_*"):
    if not run.name[4:].isdigit():
      continue
    for p in run.iterdir():
      if p.name.isdigit() and int(run.name[4:]) + int(p.name) > best[1]:
        best = (p, int(run.name[4:]) + int(p.name))
  return best


class _TimeBudget(Exception):
  pass


def _ppo_settings(config) -> dict:
  """Brax PPO's keyword arguments from the training config (besides env, networks, callbacks)."""
  p = config.ppo
  return dict(
      num_evals=int(config.num_evals),
      episode_length=int(p.episode_length),
      num_envs=int(p.num_envs),
      batch_size=int(p.batch_size),
      num_minibatches=int(p.num_minibatches),
      unroll_length=int(p.unroll_length),
      num_updates_per_batch=int(p.num_updates_per_batch),
      learning_rate=float(p.learning_rate),
      entropy_cost=float(p.entropy_cost),
      discounting=float(p.discounting),
      normalize_observations=True,
      reward_scaling=1.0,
      clipping_epsilon=0.2,
      max_grad_norm=1.0,
      seed=int(config.seed),
      num_eval_envs=int(p.num_eval_envs),
  )


def _progress_writer(curve: Path, rows: list, t0: float, done_steps: int, budget: float, log):
  """Brax's progress callback: appends each evaluation to ``rows`` and the learning-curve CSV,
  logs it, and stops the run (``_TimeBudget``) once ``budget`` seconds have passed."""

  def progress(step, metrics):
    row = {
        "step": done_steps + int(step),
        "wall_s": time.time() - t0,
        "eval_reward": float(metrics.get("eval/episode_reward", float("nan"))),
        "eval_fell": float(metrics.get("eval/episode_fell", float("nan"))),
    }
    rows.append(row)
    new = not curve.exists()
    with open(curve, "a", newline="") as f:
      w = csv.DictWriter(f, fieldnames=list(row))
      if new:
        w.writeheader()
      w.writerow(row)
    log(
        f"step {row['step']:>10d}  eval reward {row['eval_reward']:8.2f}  fell {row['eval_fell']:.2f}  "
        f"wall {row['wall_s']:6.0f}s"
    )
    if budget and step > 0 and row["wall_s"] > budget:
      raise _TimeBudget(row["step"])  # Brax has written this step's checkpoint already

  return progress


def _policy_meta(env, net: dict, config) -> dict:
  """The metadata saved beside the policy's weights."""
  return {
      "observation_size": locomotion_env.OBS_SIZE,
      "action_size": locomotion_env.ACT_SIZE,
      **{k: list(v) for k, v in net.items()},
      "action_scale": env.cfg.action_scale,
      "n_substeps": env.cfg.n_substeps,
      "terrain": config.terrain,
      "body_collision_in_training": bool(config.get("body_collision", False)),
      "privileged_critic": env.cfg.privileged_critic,
  }


def train_policy(config, workdir, log=print) -> dict:
  ensure_brax_compat()
  from brax.training.agents.ppo import networks as ppo_networks
  from brax.training.agents.ppo import train as ppo

  workdir = Path(workdir).absolute()
  workdir.mkdir(parents=True, exist_ok=True)
  ckpt_dir = workdir / "checkpoints"
  scene = sim_scene.build_scene(
      sim_scene.SceneConfig(body_collision=bool(config.get("body_collision", False)))
  )
  budget = float(config.get("time_budget_s", 0) or 0)
  dist = terrain.load_distribution(config.terrain)
  sim_scene.check_distribution(dist, scene.cfg)
  env = locomotion_env.AnymalJoystick(scene, dist=dist)
  restore, done_steps = latest_checkpoint(ckpt_dir)
  remaining = int(config.num_timesteps) - done_steps
  if remaining <= 0:
    log(f"training already complete ({done_steps} steps in {ckpt_dir})")
  p = config.ppo
  net = dict(
      policy_hidden_layer_sizes=tuple(p.policy_hidden),
      value_hidden_layer_sizes=tuple(p.value_hidden),
  )
  keys = (
      {"policy_obs_key": "state", "value_obs_key": "privileged_state"}
      if env.cfg.privileged_critic
      else {}
  )
  factory = functools.partial(ppo_networks.make_ppo_networks, **net, **keys)
  curve = workdir / "learning_curve.csv"
  t0 = time.time()
  rows = []

  progress = _progress_writer(curve, rows, t0, done_steps, budget, log)
  meta = _policy_meta(env, net, config)

  def export(step, make_policy_fn, params):
    # every evaluation: a run killed mid-way still leaves its latest policy behind
    del make_policy_fn
    policy_io.save_policy(
        workdir / "policy.npz",
        policy_io.policy_normalizer(params[0]),
        params[1],
        {**meta, "trained_steps": done_steps + int(step)},
    )

  rand = functools.partial(locomotion_env.randomize, scene=scene)
  trained_to = int(config.num_timesteps)
  try:
    _, params, _ = ppo.train(
        environment=env,
        num_timesteps=max(remaining, 0),
        **_ppo_settings(config),
        network_factory=factory,
        randomization_fn=rand,
        progress_fn=progress,
        policy_params_fn=export,
        save_checkpoint_path=str(ckpt_dir / f"run_{done_steps:012d}"),
        restore_checkpoint_path=str(restore) if restore is not None and remaining > 0 else None,
    )
    policy_io.save_policy(
        workdir / "policy.npz",
        policy_io.policy_normalizer(params[0]),
        params[1],
        {**meta, "trained_steps": trained_to},
    )
  except _TimeBudget as stop:  # policy.npz and the checkpoint of that step exist already
    trained_to = int(stop.args[0])
    log(f"time budget {budget:.0f}s reached at step {trained_to}; resume with the same workdir")
  return _record_run(
      workdir, config, rows, time.time() - t0, trained_to, done_steps, restore, curve
  )


def _record_run(workdir: Path, config, rows, wall, trained_to, done_steps, restore, curve) -> dict:
  """Appends this run's summary to ``training.json`` (and ``training_last.json``), redraws
  the learning curve; returns the summary."""
  done = max(trained_to - done_steps, 0)
  summary = {
      "steps_this_run": done,
      "total_steps": trained_to,
      "target_steps": int(config.num_timesteps),
      "wall_s": wall,
      "steps_per_s_overall": done / wall if wall > 0 else None,
      "steps_per_s_between_evals": _rate(rows),
      "first_eval_wall_s": rows[0]["wall_s"] if rows else None,
      "body_collision": bool(config.get("body_collision", False)),
      "num_envs": int(config.ppo.num_envs),
      "device": jax.devices()[0].device_kind,
      "resumed_from": str(restore) if restore else None,
  }
  runs = (
      json.loads((workdir / "training.json").read_text())
      if (workdir / "training.json").exists()
      else []
  )
  runs = runs if isinstance(runs, list) else [runs]
  (workdir / "training.json").write_text(json.dumps(runs + [summary], indent=2))
  (workdir / "training_last.json").write_text(json.dumps(summary, indent=2))
  _plot_curve(curve, workdir / "learning_curve.png")
  return summary


def _rate(rows):
  """Env steps per second between the first and the last evaluation of this run (excludes
  compilation and the first evaluation)."""
  if len(rows) < 2 or rows[-1]["wall_s"] <= rows[0]["wall_s"]:
    return None
  return (rows[-1]["step"] - rows[0]["step"]) / (rows[-1]["wall_s"] - rows[0]["wall_s"])


def _plot_curve(csv_path: Path, png_path: Path):
  if not csv_path.exists():
    return
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  with open(csv_path) as f:
    rows = list(csv.DictReader(f))
  if not rows:
    return
  fig, ax = plt.subplots(figsize=(6, 4))
  ax.plot([int(r["step"]) for r in rows], [float(r["eval_reward"]) for r in rows], marker="o")
  ax.set_xlabel("environment steps")
  ax.set_ylabel("eval episode reward")
  ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(png_path, dpi=110)
  plt.close(fig)


def pack(workdir, tar, cache=None) -> str:
  """One tar of a locomotion workdir to move a training between machines: the newest
  checkpoint only (enough to resume), the learning curve, the run log and the policy (and
  the compilation-cache folder ``cache``); unpack it from the same working directory."""
  import tarfile

  w = Path(workdir)
  if not w.is_dir():
    raise FileNotFoundError(f"config.workdir: {w} is not a locomotion workdir")
  ckpt, steps = latest_checkpoint(w / "checkpoints")
  with tarfile.open(tar, "w") as t:
    for name in ("learning_curve.csv", "training.json", "policy.npz"):
      if (w / name).exists():
        t.add(w / name)
    if ckpt is not None:
      t.add(ckpt)
    if cache and Path(cache).exists():
      t.add(cache)
  return f"packed {w} (checkpoint at {steps} steps: {ckpt}) into {tar}"
