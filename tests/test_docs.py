"""The documentation speaks of the software: no development-process words in the README,
docs/, the package or the scripts; every command in the README's tables parses."""

import codecs
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# words and phrases about how the work was organised, not about the software; kept in ROT13
# (codecs "rot13": letters only, so every regex is the same) so that this file, like the
# documents it checks, spells none of them
PROCESS_WORDS = [
    codecs.decode(w, "rot13")
    for w in [
        "\\ofrffvbaf?\\o",
        "\\oyrag\\o",
        "\\oyrnfrf?\\o",
        "\\oonpx-?bssf?\\o",
        "\\objrq\\o",
        "\\oershfrq (pnyyf?|erdhrfgf?|znpuvarf?)\\o",
        "\\o(pnyyf?|erdhrfgf?) (jrer |jnf )?ershfrq\\o",
        "\\opnyy yvzvgf?\\o",
        "\\o\\q+-zvahgr pnyyf?\\o",
        "\\oarkg (tch )?(ebhaq|frffvba)\\o",
        "\\ovffhr #?\\q+\\o",
    ]
]
_PATTERN = re.compile("|".join(PROCESS_WORDS), re.IGNORECASE)


def _documents():
  files = [
      ROOT / "README.md",
      *sorted((ROOT / "docs").rglob("*.md")),
      *sorted((ROOT / "terrains").glob("*.md")),
  ]
  for folder, exts in (
      ("superedge_jax", (".py",)),
      ("experiments", (".py", ".sh", ".md", ".ipynb")),
      ("benchmarks", (".py", ".sh", ".md")),
  ):
    files += [p for p in sorted((ROOT / folder).rglob("*")) if p.suffix in exts]
  return files


def process_word_hits(text: str):
  """``[(line number, matched text)]`` of the process words in ``text``."""
  return [
      (i, m.group(0))
      for i, line in enumerate(text.splitlines(), 1)
      for m in _PATTERN.finditer(line)
  ]


def test_word_list_catches_process_words():
  text = codecs.decode(
      "bar yvar\nzrnfherq va frffvba 12 ba gur yrag znpuvar\npnyyf jrer ershfrq; gur TCH eha vf bjrq",
      "rot13",
  )
  hits = [w.lower() for _, w in process_word_hits(text)]
  assert hits == [
      codecs.decode(w, "rot13") for w in ["frffvba", "yrag", "pnyyf jrer ershfrq", "bjrq"]
  ]
  assert process_word_hits("the release of a voxel; slots are released; a silent talent") == []
  assert process_word_hits("fixed in issue 9") == [(1, "issue 9")]


def test_no_process_history_in_docs_package_or_scripts():
  found = []
  for path in _documents():
    for line, word in process_word_hits(path.read_text(errors="replace")):
      found.append(f"{path.relative_to(ROOT)}:{line}: {word!r}")
  assert not found, "process words found:\n" + "\n".join(found)


def readme_table_modules():
  """The ``python -m experiments.X`` modules named in the tables (rows starting with '|') of
  the README and of docs/scripts.md, the full list it links to."""
  rows = [
      line
      for f in ("README.md", "docs/scripts.md")
      for line in (ROOT / f).read_text().splitlines()
      if line.startswith("|")
  ]
  text = "\n".join(rows)
  mods = set(re.findall(r"python -m ((?:experiments|benchmarks)\.\w+)", text))
  # a row listing several benchmarks names the later ones by their script name alone
  for row in rows:
    if "python -m benchmarks.bench_" in row:
      mods |= {f"benchmarks.{m}" for m in re.findall(r"`(bench_\w+)`", row)}
  return sorted(mods)


@pytest.mark.slow
def test_every_readme_command_parses():
  mods = readme_table_modules()
  assert len(mods) >= 15 and "experiments.pipeline" in mods, mods
  for m in mods:
    assert (
        ROOT / (m.replace(".", "/") + ".py")
    ).exists(), f"README names {m}, which does not exist"
  # each command forked from one process that imported the shared libraries (help_runner.py),
  # the package's own CLI too: the same exit status and output as one process per command
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  runner = [sys.executable, str(ROOT / "tests" / "help_runner.py")]
  r = subprocess.run(
      runner + mods + ["superedge_jax.pipeline.cli"],
      cwd=ROOT,
      env=env,
      capture_output=True,
      text=True,
      timeout=600,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  results = [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]
  assert [x["module"] for x in results] == mods + ["superedge_jax.pipeline.cli"], r.stdout[-2000:]
  failed = [
      f"{x['module']} --help: exit {x['returncode']}\n{x['output'][-600:]}"
      for x in results
      if x["returncode"] != 0
      or len(x["output"].strip().splitlines()) < 3
      or "Failed to import warp" in x["output"]
      # a script configured by --config.<key> lists its keys and their defaults (the main job's
      # CLI its main keys with their meanings, and its config sections)
      or (
          "--config." in x["output"]
          and "keys (--config.<key>=<value>)" not in x["output"]
          and "config sections:" not in x["output"]
      )
  ]
  assert not failed, "\n\n".join(failed)


def test_superedge_help_names_presets_keys_and_an_example():
  from superedge_jax.pipeline import cli, presets

  text = cli.help_text()
  for name in presets.PRESETS:
    assert name in text
  for key, _ in cli.MAIN_KEYS:
    assert key in text
  assert "example:" in text and "--config.collect.num_envs=" in text


@pytest.mark.parametrize(
    "arg, expected",
    [
        ("--config.nonexistent=3", "unknown config key 'nonexistent': config has keys"),
        ("--config.collect.foo=1", "unknown config key 'collect.foo': config.collect has keys"),
        ("--config.collect.num_envs=abc", "config.collect.num_envs takes an integer, got 'abc'"),
        ("--config.video.enabled=maybe", "config.video.enabled takes true or false, got 'maybe'"),
        ("--config.collect.num_envs=-3", "collect.num_envs must be an integer >= 1, got -3"),
        ("--config=experiments/configs/pipeline.py:nope", "unknown pipeline preset 'nope'"),
    ],
)
def test_bad_config_ends_in_one_line(arg, expected, capsys):
  _one_line_error(
      [
          "superedge",
          "--config=experiments/configs/pipeline.py:tiny",
          arg,
          "--config.run_dir=/nonexistent/x",
      ],
      expected,
      capsys,
  )


def test_run_dir_that_is_a_file_and_either_flag_order(tmp_path, capsys):
  f = tmp_path / "afile"
  f.write_text("")
  # the override before --config=FILE:PRESET is read as typed, and the file named in one line
  _one_line_error(
      ["superedge", f"--config.run_dir={f}", "--config=experiments/configs/pipeline.py:tiny"],
      f"config.run_dir '{f}' is a file: name a folder",
      capsys,
  )


def _one_line_error(argv, expected, capsys):
  from superedge_jax.pipeline import cli

  old = os.getcwd()
  os.chdir(ROOT)
  saved = sys.argv
  sys.argv = argv  # ml_collections' config flags read the overrides from sys.argv
  try:
    from absl import flags

    for name in [n for n in list(flags.FLAGS) if n == "config" or n.startswith("config.")]:
      delattr(flags.FLAGS, name)
    rc = cli.main(argv)
  finally:
    sys.argv = saved
    os.chdir(old)
  err = capsys.readouterr().err
  assert rc == 2
  lines = err.strip().splitlines()
  assert len(lines) == 1 and lines[0].startswith("superedge: error: ") and expected in lines[0], err
  assert "Traceback" not in err


def test_every_script_is_listed_in_the_readme_or_docs_scripts():
  listed = set(readme_table_modules())
  scripts = {
      f"experiments.{p.stem}"
      for p in (ROOT / "experiments").glob("*.py")
      if p.stem not in ("__init__", "common")
  } | {f"benchmarks.{p.stem}" for p in (ROOT / "benchmarks").glob("bench_*.py")}
  assert scripts - listed == set(), sorted(scripts - listed)


def test_every_key_of_the_main_job_and_navigate_has_a_meaning_in_help():
  """``--help`` gives each key's default and its meaning, read from the comment beside the
  key's definition (``superedge_jax.core.meanings``): a key defined without one fails here."""
  from experiments.common import config_keys_help
  from superedge_jax.navigation import study
  from superedge_jax.pipeline import presets

  for name, c in (
      ("navigate", study.get_config()),
      ("the main job", presets.get_config("cpu_demo")),
  ):
    lines = config_keys_help(c).splitlines()
    bare = [line.split("=")[0].strip() for line in lines if "  # " not in line]
    assert len(lines) > 25 and not bare, f"{name}: keys without a meaning: {bare}"
  text = config_keys_help(study.get_config())
  assert "give_up_after = 4  # after this many turn-backs the rollout ends as" in text


def test_meanings_are_read_from_fields_assignments_and_comment_blocks():
  from superedge_jax.core import meanings

  def get_config():
    c = {}
    c.alpha = 1  # the first
    # the second, said
    # over two lines
    c.beta = 2
    c.gamma = 3
    return c

  got = meanings.meanings_of(get_config)
  assert got == {"alpha": "the first", "beta": "the second, said over two lines"}
  assert (
      meanings.one_line("word " * 40, 30).endswith(" ...")
      and len(meanings.one_line("x " * 40, 30)) <= 30
  )
