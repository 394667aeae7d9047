"""The classifier's input encodings, augmentation and checkpoint input contract."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import pytest

from superedge_jax.classifier import study
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import encoding as classifier_encoding
from superedge_jax.classifier import train
from superedge_jax.data.batch import EdgeBatch
from superedge_jax.perception import edges


def _batch(h, c, d=1.0, look=0):
  h, c = np.asarray(h, np.float32), np.asarray(c, np.float32)
  n = len(h)
  return EdgeBatch(
      h,
      c,
      np.zeros(n, np.float32),
      np.zeros(n, np.float32),
      np.full(n, look, np.int32),
      np.full(n, d, np.float32),
  )


def test_masked_and_paper_encoding_of_hand_built_patches():
  # 2 x 2 patches relative to the base: all seen, mixed, none seen
  h = [[[-0.5, -0.6], [-0.4, -0.1]], [[-0.5, 0.0], [-0.3, 0.0]], [[0.0, 0.0], [0.0, 0.0]]]
  c = [[[1, 2], [1, 3]], [[4, 0], [2, 0]], [[0, 0], [0, 0]]]
  spec = classifier_encoding.InputSpec(
      height_scale=0.5, count_scale=3.0, distance_scale=2.0, stats=False
  )
  x, aux = classifier_encoding.make_inputs(_batch(h, c, d=3.0), spec)
  assert x.shape == (3, 2, 2, 3) and aux.shape == (3, 3)
  # all seen: the median of the four cells (-0.45) is the reference
  np.testing.assert_allclose(x[0, ..., 0], (np.array(h[0]) + 0.45) / 0.5, atol=1e-6)
  # mixed: the median of the two seen cells (-0.4); the unseen cells sit at it (0), not at the base
  np.testing.assert_allclose(x[1, ..., 0], [[-0.2, 0.0], [0.2, 0.0]], atol=1e-6)
  np.testing.assert_array_equal(x[1, ..., 1], [[1, 0], [1, 0]])
  np.testing.assert_allclose(
      x[1, ..., 2], np.log1p(np.array(c[1], float)) / np.log1p(3.0), atol=1e-6
  )
  # none seen: zeros everywhere, no NaN
  np.testing.assert_array_equal(x[2], 0.0)
  np.testing.assert_allclose(aux, [[1.5, 1.0, -0.9], [1.5, 0.5, -0.8], [1.5, 0.0, 0.0]], atol=1e-6)
  assert classifier_encoding.input_dims(spec) == (3, 3)
  # the paper's: heights relative to the base as stored, no mask, the distance alone
  p = classifier_encoding.InputSpec(
      encoding="paper", stats=False, height_scale=0.5, use_counts=False, distance_scale=2.0
  )
  xp, auxp = classifier_encoding.make_inputs(_batch(h, c, d=3.0), p)
  np.testing.assert_allclose(xp[..., 0], np.array(h) / 0.5, atol=1e-6)
  assert xp.shape == (3, 2, 2, 1) and classifier_encoding.input_dims(p) == (1, 1)
  np.testing.assert_allclose(auxp, [[1.5]] * 3)


@pytest.mark.parametrize("model", ["cnn", "mlp", "linear"])
def test_unseen_cell_looks_like_ground_at_base_height_only_under_the_paper_encoding(model):
  rng = np.random.default_rng(0)
  h = rng.normal(-0.5, 0.05, (1, 8, 8)).astype(np.float32)
  c = np.ones((1, 8, 8), np.float32)
  unseen, flat = h.copy(), h.copy()
  c_unseen = c.copy()
  unseen[0, 2:5, 3:6] = 0.0  # not observed: stored at the fill value (the base's height)
  c_unseen[0, 2:5, 3:6] = 0.0
  flat[0, 2:5, 3:6] = 0.0  # observed ground at the base's height
  for enc, same in (("paper", True), ("masked", False)):
    cfg = train.TrainConfig(
        model=model, spec=classifier_encoding.InputSpec(encoding=enc, stats=enc == "masked")
    )
    a, b = _batch(unseen, c_unseen), _batch(flat, c)
    net = train.build_model(cfg)
    xa, aa = classifier_encoding.make_inputs(a, cfg.spec)
    params = net.init(jax.random.key(1), xa, aa)["params"]
    oa = classifier_checkpoints.classifier_outputs(cfg, params, a)
    ob = classifier_checkpoints.classifier_outputs(cfg, params, b)
    assert bool(jnp.allclose(oa, ob)) == same, (enc, oa, ob)


def test_mirror_is_the_reflection_across_the_edge_axis():
  """The patch of a point cloud reflected across the edge's line is the mirrored patch."""
  cfg = edges.EdgeConfig(frame="edge", grid=8, half_side=1.0)
  rng = np.random.default_rng(3)
  a, b = jnp.array([1.0, 2.0]), jnp.array([2.2, 2.9])
  pts = np.concatenate([rng.uniform(0, 3.5, (4000, 2)), rng.normal(0, 0.2, (4000, 1))], axis=1)
  # an asymmetric hazard: a block on the edge's left only
  e = (b - a) / jnp.linalg.norm(b - a)
  left = np.array([-e[1], e[0]])
  rel = pts[:, :2] - np.asarray(0.5 * (a + b))
  pts[:, 2] += np.where((rel @ left > 0.3) & (rel @ left < 0.7), 0.4, 0.0)
  proj = rel @ np.asarray(e)
  refl = np.asarray(0.5 * (a + b)) + proj[:, None] * np.asarray(e) - (rel @ left)[:, None] * left
  pts_m = np.concatenate([refl, pts[:, 2:]], axis=1)
  valid = jnp.ones(len(pts), bool)
  f = edges.edge_heightfield(jnp.asarray(pts, jnp.float32), valid, a, b, 0.0, cfg)
  fm = edges.edge_heightfield(jnp.asarray(pts_m, jnp.float32), valid, a, b, 0.0, cfg)
  assert float(jnp.max(jnp.abs(f.heights - f.heights[::-1]))) > 0.2  # the patch is asymmetric
  spec = classifier_encoding.InputSpec()
  x, _ = classifier_encoding.make_inputs(_batch(f.heights[None], f.counts[None]), spec)
  xm, _ = classifier_encoding.make_inputs(_batch(fm.heights[None], fm.counts[None]), spec)
  np.testing.assert_allclose(classifier_encoding.mirror(x), xm, atol=1e-5)


def test_augmentations_are_symmetries_of_each_example():
  x = jax.random.normal(jax.random.key(0), (64, 6, 6, 2))
  m = classifier_encoding.augment_inputs(jax.random.key(1), x, "mirror")
  is_id = jnp.all(m == x, axis=(1, 2, 3))
  is_m = jnp.all(m == classifier_encoding.mirror(x), axis=(1, 2, 3))
  assert bool(jnp.all(is_id | is_m)) and 10 < int(is_m.sum()) < 54
  d = classifier_encoding.augment_inputs(jax.random.key(2), x, "dihedral")
  sym = jnp.stack(
      [
          jnp.all(d == jnp.rot90(v, k, axes=(1, 2)), axis=(1, 2, 3))
          for v in (x, classifier_encoding.mirror(x))
          for k in range(4)
      ]
  )
  assert bool(jnp.all(sym.sum(0) == 1)) and int(jnp.sum(jnp.any(sym, axis=1))) == 8
  assert classifier_encoding.augment_inputs(jax.random.key(1), x, "none") is x


def test_bad_encoding_and_training_settings_name_the_key():
  with pytest.raises(ValueError, match="spec.encoding must be one of"):
    train.TrainConfig(spec=classifier_encoding.InputSpec(encoding="raw")).validate()
  with pytest.raises(ValueError, match="train.augment must be one of"):
    train.TrainConfig(augment="rotate").validate()
  with pytest.raises(ValueError, match="train.schedule must be one of"):
    train.TrainConfig(schedule="step").validate()
  with pytest.raises(ValueError, match="train.dropout"):
    train.TrainConfig(dropout=1.0).validate()


def test_checkpoint_keeps_its_input_and_one_without_it_is_refused(tmp_path):
  cfg = train.TrainConfig(model="linear")
  channels, n_aux = classifier_encoding.input_dims(cfg.spec)
  x, aux = jnp.zeros((1, 8, 8, channels)), jnp.zeros((1, n_aux))
  params = train.build_model(cfg).init(jax.random.key(0), x, aux)["params"]
  path = classifier_checkpoints.save_classifier(tmp_path / "m", params, cfg, 8)
  meta = json.loads((path / classifier_checkpoints.CONFIG_FILE).read_text())
  assert meta["config"]["input"] == {"grid": 8, "channels": 3, "aux": 15, "encoding": "masked"}
  assert classifier_checkpoints.load_classifier(path)[1] == cfg
  # a spec saved before spec.stats existed had no statistics inputs: it reads as stats=False,
  # in a checkpoint and in a run's config alike
  old = dataclasses.replace(cfg, spec=classifier_encoding.InputSpec(stats=False))
  o_channels, o_aux = classifier_encoding.input_dims(old.spec)
  o_params = train.build_model(old).init(
      jax.random.key(0), jnp.zeros((1, 8, 8, o_channels)), jnp.zeros((1, o_aux))
  )["params"]
  o_path = classifier_checkpoints.save_classifier(tmp_path / "old", o_params, old, 8)
  o_meta = json.loads((o_path / classifier_checkpoints.CONFIG_FILE).read_text())
  del o_meta["config"]["spec"]["stats"]
  (o_path / classifier_checkpoints.CONFIG_FILE).write_text(json.dumps(o_meta))
  assert classifier_checkpoints.load_classifier(o_path)[1] == old
  run_config = study.training_sections()
  spec = run_config.spec.to_dict()
  del spec["stats"]
  run_config.spec = ml_collections.ConfigDict(spec)
  assert study.train_config(run_config, "linear").spec == old.spec
  assert (
      study.train_config(study.training_sections(), "linear").spec == cfg.spec
  )  # a spec with it: its own
  del meta["config"]["input"]
  (path / classifier_checkpoints.CONFIG_FILE).write_text(json.dumps(meta))
  with pytest.raises(ValueError, match="lacks config.input"):
    classifier_checkpoints.load_classifier(path)


def test_patch_stats_are_the_tree_baselines_statistics_and_mirror_invariant():
  """The learned models' statistics inputs (``classifier_encoding.patch_stats``, JAX) equal the tree
  baseline's NumPy ``patch_features`` (but the distance), on random patches and the edge cases
  (nothing, one cell, every cell observed); the mirror across the edge axis leaves them as
  they are, so mirror augmentation keeps inputs and statistics consistent."""
  from superedge_jax.classifier import baselines

  rng = np.random.default_rng(0)
  n, g = 40, 8
  h = rng.normal(0.0, 0.2, (n, g, g)).astype(np.float32)
  c = (rng.random((n, g, g)) < rng.random((n, 1, 1))) * rng.integers(1, 9, (n, g, g))
  c[0], c[1], c[2] = 0, 0, 3  # nothing, then one cell, then every cell observed
  c[1, 3, 4] = 2
  c = c.astype(np.float32)
  d = rng.random(n).astype(np.float32)
  ref = baselines.patch_features(h, c, d)[:, : len(classifier_encoding.STATS)]
  got = np.asarray(jax.jit(classifier_encoding.patch_stats)(h, c))
  assert list(baselines.FEATURES[: len(classifier_encoding.STATS)]) == list(
      classifier_encoding.STATS
  )
  np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6)
  np.testing.assert_array_equal(got[0], 0.0)
  flipped = np.asarray(
      classifier_encoding.patch_stats(
          np.asarray(classifier_encoding.mirror(h)), np.asarray(classifier_encoding.mirror(c))
      )
  )
  np.testing.assert_allclose(flipped, got, rtol=1e-6, atol=1e-7)
  spec = classifier_encoding.InputSpec()  # the default: the statistics on
  b = EdgeBatch(h, c, np.zeros(n), np.zeros(n), np.zeros(n, np.int32), d)
  x, aux = classifier_encoding.make_inputs(b, spec)
  assert (
      (x.shape[-1], aux.shape[-1])
      == classifier_encoding.input_dims(spec)
      == (3, 3 + len(classifier_encoding.STATS))
  )
  plain = classifier_encoding.make_inputs(b, classifier_encoding.InputSpec(stats=False))
  np.testing.assert_array_equal(aux[:, :3], plain[1])  # the statistics come after the usual scalars
  with pytest.raises(ValueError, match="spec.stats=True needs spec.encoding='masked'"):
    classifier_encoding.InputSpec(stats=True, encoding="paper").validate()
