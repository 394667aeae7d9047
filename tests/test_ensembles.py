"""Test-time mirroring and seed ensembles: the network input's mirror against the inputs of a
patch mirrored by hand, and the study's AUCs against scikit-learn on the checkpoints' own
logits."""

import pytest
import dataclasses

import jax
import numpy as np
from sklearn.metrics import roc_auc_score

from superedge_jax.classifier import ensembles
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import encoding as classifier_encoding
from superedge_jax.classifier import train as classifier_train
from superedge_jax.classifier.study import checkpoint_dir
from superedge_jax.data import dataset, synthetic
from superedge_jax.data.batch import EdgeBatch


def _mirror_batch(batch: EdgeBatch) -> EdgeBatch:
  """The reference: every patch mirrored across the edge axis (rows reversed), by hand."""
  return batch._replace(
      heights=np.asarray(batch.heights)[:, ::-1], counts=np.asarray(batch.counts)[:, ::-1]
  )


def _patch_batch():
  g = 8
  h = np.zeros((2, g, g), np.float32)
  c = np.zeros((2, g, g), np.float32)
  h[0, 1, 2:5], c[0, 1, 2:5] = 0.3, 2.0  # a ridge on one side of the edge axis only
  c[0, 5:7] = 1.0  # seen flat ground on the other side
  h[1], c[1] = np.arange(g * g).reshape(g, g) / 100.0, 1.0  # a fully seen ramp
  z = np.zeros(2, np.float32)
  return EdgeBatch(h, c, np.array([1.0, 0.0]), z, np.array([0, 1], np.int32), np.array([0.5, 2.0]))


def test_the_inputs_of_a_mirrored_patch_are_the_mirrored_inputs():
  b = _patch_batch()
  m = _mirror_batch(b)
  assert m.heights[0, 6, 2] == 0.3 and m.heights[0, 1, 2] == 0.0 and m.counts[0, 1:3].sum() == 16
  np.testing.assert_array_equal(_mirror_batch(m).heights, b.heights)
  np.testing.assert_array_equal(m.label, b.label)
  spec = classifier_encoding.InputSpec()
  x, aux = classifier_encoding.make_inputs(b, spec)
  xm, auxm = classifier_encoding.make_inputs(m, spec)
  np.testing.assert_array_equal(np.asarray(xm), np.asarray(classifier_encoding.mirror(x)))
  # the scalar inputs (the patch statistics among them) do not change under the mirror
  np.testing.assert_allclose(np.asarray(auxm), np.asarray(aux), rtol=1e-6, atol=1e-7)


@pytest.mark.slow
def test_study_matches_sklearn_on_the_checkpoints_logits(tmp_path):
  data = jax.tree.map(np.asarray, synthetic.make_synthetic(jax.random.key(0), 900, grid=8))
  for name, sl, base in (("train", slice(0, 600), 0), ("test", slice(600, 900), 1000)):
    part = jax.tree.map(lambda a: a[sl], data)
    dataset.save_chunk(tmp_path / name, 0, part, rollout=np.arange(len(part.label)) // 6 + base)
  work = tmp_path / "work"
  train = dataset.load_labelled(tmp_path / "train")
  groups = dataset.load_field(tmp_path / "train", "rollout")
  base = classifier_train.TrainConfig(model="linear", epochs=2, batch_size=32, augment="mirror")
  for k in range(2):
    cfg = dataclasses.replace(base, seed=k)
    res = classifier_train.fit(cfg, train, groups=groups)
    classifier_checkpoints.save_classifier(
        checkpoint_dir(work, "linear", k), res.params, cfg, 8, {}
    )
  out = ensembles.study(tmp_path / "train", tmp_path / "test", work, ["linear"], 2)["linear"]
  test = jax.tree.map(np.asarray, dataset.load_labelled(tmp_path / "test"))
  logits, mirrored = [], []
  for k, row in enumerate(out["seeds"]):
    cfg, bundle = classifier_checkpoints.load_classifier_bundle(checkpoint_dir(work, "linear", k))
    t0 = np.asarray(classifier_checkpoints.classifier_outputs(cfg, bundle["params"], test))
    t1 = np.asarray(
        classifier_checkpoints.classifier_outputs(cfg, bundle["params"], _mirror_batch(test))
    )
    logits.append(t0)
    mirrored.append((t0 + t1) / 2)
    assert row["seed"] == k
    np.testing.assert_allclose(row["test_auc"], roc_auc_score(test.label, t0), atol=1e-5)
    np.testing.assert_allclose(
        row["test_auc_mirror"], roc_auc_score(test.label, (t0 + t1) / 2), atol=1e-5
    )
    _, va = classifier_train.split_groups(jax.random.split(jax.random.key(k), 3)[0], groups, 0.2)
    v = np.asarray(
        classifier_checkpoints.classifier_outputs(
            cfg, bundle["params"], jax.tree.map(lambda a: np.asarray(a)[va], train)
        )
    )
    np.testing.assert_allclose(
        row["val_auc"], roc_auc_score(np.asarray(train.label)[va], v), atol=1e-5
    )
  ens = roc_auc_score(test.label, np.mean(logits, axis=0))
  np.testing.assert_allclose(out["ensemble"]["auc"], ens, atol=1e-5)
  np.testing.assert_allclose(
      out["ensemble_mirror"]["auc"], roc_auc_score(test.label, np.mean(mirrored, axis=0)), atol=1e-5
  )
  lo, hi = out["ensemble"]["auc_ci"]
  assert lo <= ens <= hi
