import jax
import numpy as np
import pytest

from superedge_jax.data import batch
from superedge_jax.data import dataset
from superedge_jax.data import synthetic


def test_chunks_round_trip_and_summary(tmp_path):
  a = synthetic.make_synthetic(jax.random.key(0), 50, grid=8)
  b = synthetic.make_synthetic(jax.random.key(1), 30, grid=8)
  dataset.save_chunk(tmp_path, 0, a, family=np.array(["bumps"] * 25 + ["pits"] * 25))
  dataset.save_chunk(tmp_path, 1, b, family=np.array(["pits"] * 30))
  assert not list(tmp_path.glob(".chunk_*"))  # no temporary files left behind
  got = dataset.load_examples(tmp_path)
  np.testing.assert_array_equal(got.heights, np.concatenate([a.heights, b.heights]))
  np.testing.assert_array_equal(got.label, np.concatenate([a.label, b.label]))
  s = dataset.summarize(tmp_path)
  y = np.concatenate([a.label, b.label])
  assert s["examples"] == 80 and s["chunks"] == 2
  assert s["positive_fraction"] == pytest.approx(float(y.mean()))
  assert s["by_family"]["pits"]["count"] == 55
  assert s["by_family"]["bumps"]["positive_fraction"] == pytest.approx(
      float(np.asarray(a.label[:25]).mean())
  )
  assert "by_outcome" not in s  # these chunks carry no outcome field
  dataset.save_chunk(
      tmp_path, 2, b, family=np.array(["pits"] * 30), outcome=np.array([2] * 10 + [3] * 20)
  )
  names = ("running", "goal", "fell", "stuck")
  s3 = dataset.summarize(tmp_path, names)
  assert "by_outcome" not in s3  # chunks 0 and 1 lack it
  for f in tmp_path.glob("chunk_0000[01].npz"):
    f.unlink()
  s3 = dataset.summarize(tmp_path, names)
  assert s3["by_outcome"]["fell"] == {
      "count": 10,
      "positive_fraction": pytest.approx(float(b.label[:10].mean())),
  }
  assert s3["by_outcome"]["stuck"]["count"] == 20
  lines = []  # as experiments/dataset_summary.py prints and saves it
  assert dataset.write_summary(tmp_path, names, log=lines.append) == s3
  assert lines[0].startswith("30 examples in 1 chunks") and any(
      "fell" in x and "10 examples" in x for x in lines
  )
  import json

  assert json.loads((tmp_path / "summary.json").read_text())["by_outcome"]["stuck"]["count"] == 20
  with pytest.raises(ValueError, match=r"outcome codes \[2, 3\] outside 0..1"):
    dataset.summarize(tmp_path, names[:2])
  look = np.concatenate([a.lookahead, b.lookahead])
  for k, v in s["by_lookahead"].items():
    assert v["count"] == int((look == int(k)).sum())
  # observed share: per example, the fraction of cells with a point, then averaged (plain loops)
  cnt = np.concatenate([a.counts, b.counts])
  per = [sum(1 for c in row.ravel() if c > 0) / row.size for row in cnt]
  assert s["observed_share"]["overall"] == pytest.approx(sum(per) / len(per))
  for k, v in s["observed_share"]["by_lookahead"].items():
    sel = [p for p, l in zip(per, look) if l == int(k)]
    assert v == pytest.approx(sum(sel) / len(sel))


def test_observed_share_edge_cases():
  c = np.zeros((3, 2, 2), np.float32)
  c[0, 0, 0] = 2.0  # one of four cells seen
  c[2] = 1.0  # all seen
  got = dataset.observed_share(c, np.array([1, 1, 0]))
  assert got == {"overall": pytest.approx(1.25 / 3), "by_lookahead": {"0": 1.0, "1": 0.125}}
  assert dataset.observed_share(np.zeros((0, 2, 2)), np.zeros(0, np.int32)) == {
      "overall": None,
      "by_lookahead": {},
  }
  with pytest.raises(ValueError, match="counts has"):
    dataset.observed_share(c, np.array([0, 1]))


def test_corrupt_or_missing_chunks_name_the_file(tmp_path):
  with pytest.raises(FileNotFoundError, match="does not exist"):
    dataset.load_examples(tmp_path / "nope")
  with pytest.raises(FileNotFoundError, match="no chunk_"):
    dataset.load_examples(tmp_path)
  (tmp_path / "chunk_00000.npz").write_bytes(b"not a zip")
  with pytest.raises(ValueError, match="chunk_00000.npz"):
    dataset.load_examples(tmp_path)


def test_fall_labels_keep_only_the_positives_of_rollouts_that_fell(tmp_path):
  a = synthetic.make_synthetic(jax.random.key(2), 40, grid=8)
  out = np.array([batch.FELL] * 15 + [batch.STUCK] * 15 + [batch.GOAL] * 10)
  dataset.save_chunk(tmp_path / "d", 0, a, outcome=out)
  y = np.asarray(a.label)
  assert y[:30].sum() > 0 and y[15:30].sum() > 0  # both failures have positives to tell apart
  fall = dataset.load_labelled(tmp_path / "d", "fall")
  np.testing.assert_array_equal(fall.label, np.where(out == batch.FELL, y, 0))
  np.testing.assert_array_equal(fall.heights, a.heights)
  np.testing.assert_array_equal(
      dataset.load_labelled(tmp_path / "d").label, y
  )  # "failure": as collected
  with pytest.raises(ValueError, match="'crash' unknown"):
    dataset.load_labelled(tmp_path / "d", "crash")
  dataset.save_chunk(tmp_path / "e", 0, a)
  with pytest.raises(ValueError, match="without the 'outcome' field"):
    dataset.load_labelled(tmp_path / "e", "fall")


def test_blame_labels_load_with_their_weights(tmp_path):
  a = synthetic.make_synthetic(jax.random.key(6), 12, grid=8)
  blame = np.array([1, 0, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0], np.int8)
  w = np.where(blame == 1, 0.5, 1.0).astype(np.float32)
  dataset.save_chunk(tmp_path / "d", 0, a, blame=blame, blame_weight=w, rollout=np.arange(12) // 3)
  b = dataset.load_labelled(tmp_path / "d", "blame")
  np.testing.assert_array_equal(b.label, blame.astype(np.float32))
  np.testing.assert_array_equal(b.heights, a.heights)
  np.testing.assert_array_equal(dataset.example_weights(tmp_path / "d", "blame"), w)
  np.testing.assert_array_equal(dataset.example_weights(tmp_path / "d", "failure"), 1.0)
  dataset.save_chunk(tmp_path / "e", 0, a)
  with pytest.raises(ValueError, match="without the 'blame' field"):
    dataset.load_labelled(tmp_path / "e", "blame")


def test_true_heights_replace_the_observed_ones_with_every_cell_known(tmp_path):
  a = synthetic.make_synthetic(jax.random.key(3), 20, grid=8)
  true = np.asarray(jax.random.normal(jax.random.key(4), (20, 8, 8)), np.float16)
  dataset.save_chunk(tmp_path / "d", 0, a, heights_true=true, outcome=np.full(20, batch.FELL))
  b = dataset.load_labelled(tmp_path / "d", heights="true")
  np.testing.assert_array_equal(b.heights, true.astype(np.asarray(a.heights).dtype))
  np.testing.assert_array_equal(b.counts, 1.0)
  np.testing.assert_array_equal(b.label, a.label)  # the same edges and labels
  np.testing.assert_array_equal(
      dataset.load_labelled(tmp_path / "d").heights, a.heights
  )  # "observed": as binned
  with pytest.raises(ValueError, match="heights 'exact' unknown"):
    dataset.load_labelled(tmp_path / "d", heights="exact")
  dataset.save_chunk(tmp_path / "e", 0, a)
  with pytest.raises(ValueError, match="without the 'heights_true' field"):
    dataset.load_labelled(tmp_path / "e", heights="true")


def test_validation_split_by_rollout_keeps_every_rollout_on_one_side():
  from superedge_jax.classifier import train

  groups = np.repeat(np.arange(40), np.arange(1, 41))  # 40 rollouts of 1..40 edges
  tr, va = train.split_groups(jax.random.key(0), groups, 0.2)
  assert len(tr) + len(va) == len(groups) and not set(tr) & set(va)
  assert not set(groups[tr]) & set(groups[va])  # no rollout on both sides
  assert len(set(groups[va])) == 8  # a fifth of the rollouts
  with pytest.raises(ValueError, match="at least 2 groups"):
    train.split_groups(jax.random.key(0), np.zeros(10), 0.2)
  a = synthetic.make_synthetic(jax.random.key(5), 300, grid=8)
  res = train.fit(
      train.TrainConfig(model="linear", epochs=1, batch_size=32), a, groups=np.arange(300) // 10
  )
  assert len(res.history) == 1


def test_validation_split_by_terrain_family_holds_out_whole_families(tmp_path):
  import ml_collections

  from superedge_jax.classifier import study, train

  a = synthetic.make_synthetic(jax.random.key(6), 200, grid=8)
  families = np.array(["bumps", "flat", "stairs", "slopes", "pits"])
  rollout = np.arange(200) // 10  # 20 rollouts of 10 edges, each on one family
  dataset.save_chunk(tmp_path / "d", 0, a, rollout=rollout, family=families[rollout % 5])
  cfg = ml_collections.ConfigDict(
      {"data": {"source": "dataset", "train_path": str(tmp_path / "d")}, "train": {}}
  )
  groups = {}
  for split in ("rollout", "family"):
    cfg.train.val_split = split
    groups[split], _ = study._split_groups_and_weights(cfg)
  np.testing.assert_array_equal(groups["rollout"], rollout)
  np.testing.assert_array_equal(groups["family"], families[rollout % 5])
  tr, va = train.split_groups(jax.random.key(0), groups["family"], 0.2)
  held = set(groups["family"][va])
  assert len(held) == 1 and not held & set(groups["family"][tr])  # one family of five, whole
  assert not set(rollout[va]) & set(rollout[tr])  # so every rollout stays whole too
  cfg.train.val_split = "terrain"
  with pytest.raises(ValueError, match="val_split must be one of .*'family'"):
    study.val_split_of(cfg)
  dataset.save_chunk(tmp_path / "e", 0, a, rollout=rollout)
  cfg.data.train_path, cfg.train.val_split = str(tmp_path / "e"), "family"
  with pytest.raises(ValueError, match="val_split='family' needs the family of every example"):
    study._split_groups_and_weights(cfg)
