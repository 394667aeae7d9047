"""Saving and loading the locomotion policy without the training code.

A policy file is an ``.npz`` of the observation normaliser and policy network parameters
(flattened state dicts) plus a JSON of the network factory's arguments. ``load_policy``
rebuilds Brax's PPO inference function from them: ``policy(obs) -> action`` (deterministic),
jittable and vmappable.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Mapping
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

SHIPPED = (
    Path(__file__).resolve().parents[2] / "assets" / "anymal_policy.npz"
)  # superedge_jax/assets/


def _flatten(d, prefix=""):
  out = {}
  for k, v in d.items():
    key = f"{prefix}/{k}" if prefix else str(k)
    if isinstance(v, dict):
      out.update(_flatten(v, key))
    else:
      out[key] = np.asarray(v)
  return out


def _unflatten(flat):
  root = {}
  for key, v in flat.items():
    parts = key.split("/")
    node = root
    for p in parts[:-1]:
      node = node.setdefault(p, {})
    node[parts[-1]] = v
  return root


def _networks(meta):
  from brax.training.acme import running_statistics
  from brax.training.agents.ppo import networks as ppo_networks

  return ppo_networks.make_ppo_networks(
      meta["observation_size"],
      meta["action_size"],
      preprocess_observations_fn=running_statistics.normalize,
      policy_hidden_layer_sizes=tuple(meta["policy_hidden_layer_sizes"]),
      value_hidden_layer_sizes=tuple(meta["value_hidden_layer_sizes"]),
  )


def _templates(meta):
  from brax.training import acme
  from brax.training.acme import running_statistics

  nets = _networks(meta)
  norm = running_statistics.init_state(
      acme.specs.Array((meta["observation_size"],), jnp.dtype("float32"))
  )
  pol = nets.policy_network.init(jax.random.PRNGKey(0))
  return nets, norm, pol


def policy_normalizer(normalizer_params, obs_key: str = "state"):
  """The policy's part of a (possibly dict-observation) normaliser: with an asymmetric
  critic Brax normalises every observation key, and the exported policy needs only its own."""
  if not isinstance(normalizer_params.mean, Mapping):
    return normalizer_params
  from brax.training.networks import normalizer_select

  return normalizer_select(normalizer_params, obs_key)


def save_policy(path, normalizer_params, policy_params, meta: dict) -> Path:
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  flat = {}
  flat.update(_flatten(serialization.to_state_dict(normalizer_params), "normalizer"))
  flat.update(_flatten(serialization.to_state_dict(policy_params), "policy"))
  flat["meta_json"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
  tmp = path.with_suffix(".tmp.npz")
  np.savez_compressed(tmp, **flat)
  tmp.replace(path)
  return path


# the policies this process has loaded, by file contents: loading the same file again gives the
# same function, so the collectors built for it reuse their compiled programs
_LOADED: dict = {}


def load_policy(path=None):
  """(policy, meta): ``policy(obs (..., 45)) -> action (..., 12)`` from a policy file
  (default: the policy shipped in the package). A file of the same contents gives the same
  function again (and a copy of its meta)."""
  path = Path(path) if path is not None else SHIPPED
  if not path.exists():
    raise FileNotFoundError(f"locomotion policy file {path} does not exist")
  raw = path.read_bytes()
  key = hashlib.sha256(raw).hexdigest()
  if key not in _LOADED:
    _LOADED[key] = _read_policy(path, raw)
  policy, meta = _LOADED[key]
  return policy, json.loads(json.dumps(meta))


def _read_policy(path: Path, raw: bytes):
  from brax.training.agents.ppo import networks as ppo_networks

  try:
    with np.load(io.BytesIO(raw), allow_pickle=False) as z:
      flat = {k: z[k] for k in z.files}
    meta = json.loads(bytes(flat.pop("meta_json")).decode())
  except Exception as e:
    raise ValueError(f"locomotion policy file {path} is unreadable or corrupt: {e}") from e
  tree = _unflatten(flat)
  nets, norm_t, pol_t = _templates(meta)
  norm = serialization.from_state_dict(norm_t, jax.tree.map(jnp.asarray, tree["normalizer"]))
  pol = serialization.from_state_dict(pol_t, jax.tree.map(jnp.asarray, tree["policy"]))
  infer = ppo_networks.make_inference_fn(nets)((norm, pol), deterministic=True)

  def policy(obs):
    act, _ = infer(obs, jax.random.PRNGKey(0))
    return act

  return policy, meta


def zero_policy(obs):
  """A standing stand-in for tests and smoke runs: zero joint offsets. One function, so that
  collectors built for it again in one process reuse their compiled programs."""
  return 0.0 * obs[..., :12]


# joint offsets that fold the legs under the body: the robot drops onto its belly
FOLD = (0.0, 1.0, -1.0, 0.0, 1.0, -1.0, 0.0, -1.0, 1.0, 0.0, -1.0, 1.0)


def fold_left_policy(obs):
  """A stand-in whose robot stands, and folds its legs and falls once its command turns it left
  (yaw rate above 0.1 rad/s, the observation's last value): falls and safe edges in a second of
  simulated time, so that a smoke run (the ``tiny`` preset) has both classes to learn."""
  fold = 6.0 * jnp.asarray(FOLD, jnp.float32)
  return jnp.where(obs[..., -1:] > 0.1, fold, 0.0 * obs[..., :12])


STAND_INS = {"zero": zero_policy, "fold_left": fold_left_policy}


def policy_by_name(name: str = ""):
  """The policy a config's ``policy`` value names: "" the shipped one, a stand-in of
  :data:`STAND_INS` for tests and smoke runs ("zero": standing; "fold_left": falls when turned
  left; never a default), anything else a policy file."""
  if name in STAND_INS:
    return STAND_INS[name]
  return load_policy(name or None)[0]
