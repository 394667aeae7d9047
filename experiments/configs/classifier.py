"""Default config for experiments/train_classifier.py and experiments/evaluate.py.

Override on the command line, e.g. ``--config.train.epochs=5 --config.data.n_train=2000``.
"""

import ml_collections

from superedge_jax.classifier.study import training_sections


def get_config():
  c = ml_collections.ConfigDict()
  c.workdir = "runs/classifier"
  c.data = ml_collections.ConfigDict(
      {
          "source": "synthetic",  # "synthetic" or "dataset"
          "train_path": "",  # dataset folders (source = "dataset")
          "test_path": "",
          "n_train": 6000,  # synthetic sizes
          "n_test": 2000,
          "grid": 16,
          "max_lookahead": 4,
          "seed": 0,
      }
  )
  c.models = "cnn,one_conv,mlp,linear,rescnn"
  c.update(
      training_sections()
  )  # train and spec: the classifier study's (superedge_jax.classifier.study)
  return c
