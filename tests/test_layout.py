"""The package's layout follows the data flow: each stage imports only from itself and the
stages before it, every stage says what comes in and what goes out, and no function in the
package grows past 80 lines."""

import ast
import os
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "superedge_jax"
# the research programs: a package of their own on top of the library's stages
STUDIES = PKG.parent / "superedge_studies"

# the stages in the order data flows through them
STAGES = (
    "core",
    "sim",
    "perception",
    "planning",
    "data",
    "rollout",
    "classifier",
    "navigation",
    "pipeline",
)


def stage_of(module: str):
  """The stage of a dotted module name under superedge_jax (None for the package root)."""
  parts = module.split(".")
  if parts[0] != "superedge_jax" or len(parts) < 2:
    return None
  if parts[1] not in STAGES:
    raise AssertionError(f"{module} lies in no stage package ({', '.join(STAGES)})")
  return parts[1]


def _modules(pkg=PKG):
  for p in sorted(pkg.rglob("*.py")):
    rel = p.relative_to(pkg.parent).with_suffix("")
    name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
    yield p, name


def imports_of(path: Path, module: str):
  """Every superedge_jax module ``path`` imports, at any depth (function-level imports too)."""
  tree = ast.parse(path.read_text())
  pkg = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
  out = set()
  for node in ast.walk(tree):
    if isinstance(node, ast.Import):
      out |= {a.name for a in node.names if a.name.startswith("superedge_jax")}
    elif isinstance(node, ast.ImportFrom):
      base = node.module or ""
      if node.level:
        base = ".".join(
            pkg.split(".")[: len(pkg.split(".")) - node.level + 1] + ([base] if base else [])
        )
      if base.startswith("superedge_jax"):
        out |= {f"{base}.{a.name}" for a in node.names} | {base}
  return out


def top_level_imports(path: Path) -> set:
  """The top-level package of every import of ``path`` (any depth; relative ones as ".")."""
  out = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.Import):
      out |= {a.name.split(".")[0] for a in node.names}
    elif isinstance(node, ast.ImportFrom):
      out.add("." if node.level else (node.module or "").split(".")[0])
  return out


def test_the_library_reaches_no_program_script_or_subprocess():
  """superedge_jax imports neither the research programs nor the scripts, and starts no
  process; the programs import the library and each other, never the scripts."""
  wrong = []
  for path, module in _modules():
    bad = top_level_imports(path) & {"superedge_studies", "experiments", "benchmarks", "subprocess"}
    wrong += [f"{module} imports {b}" for b in sorted(bad)]
  for path, module in _modules(STUDIES):
    wrong += [
        f"{module} imports {b}"
        for b in sorted(top_level_imports(path) & {"experiments", "benchmarks"})
    ]
  assert not wrong, "\n".join(wrong)


def test_every_module_is_in_a_stage_and_imports_only_earlier_stages():
  wrong = []
  for path, module in _modules():
    here = stage_of(module)
    if here is None:
      continue
    for imp in imports_of(path, module):
      there = stage_of(imp)
      if there is not None and STAGES.index(there) > STAGES.index(here):
        wrong.append(f"{module} ({here}) imports {imp} ({there})")
  assert not wrong, "imports against the data flow:\n" + "\n".join(sorted(wrong))


def test_every_stage_says_what_comes_in_and_goes_out():
  for stage in STAGES:
    init = PKG / stage / "__init__.py"
    assert init.exists(), f"superedge_jax/{stage}/ has no __init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    assert (
        "In:" in doc and "Out:" in doc
    ), f"superedge_jax/{stage}/__init__.py's docstring names no In: / Out:"


def test_no_function_in_the_package_is_over_80_lines():
  long = []
  for path, module in [*_modules(), *_modules(STUDIES)]:
    for node in ast.walk(ast.parse(path.read_text())):
      if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
        n = node.end_lineno - node.lineno + 1
        if n > 80:
          long.append(f"{module}.{node.name}: {n} lines")
  assert not long, "\n".join(long)


def test_the_layout_check_sees_a_backward_import(tmp_path):
  f = tmp_path / "m.py"
  f.write_text(
      "def g():\n  from superedge_jax.classifier import models\n  import superedge_jax.sim.scene\n"
  )
  imps = imports_of(f, "superedge_jax.perception.m")
  assert "superedge_jax.classifier.models" in imps and "superedge_jax.sim.scene" in imps
  assert STAGES.index(stage_of("superedge_jax.classifier.models")) > STAGES.index("perception")


def _scripts():
  root = PKG.parent
  return [
      p
      for d in ("experiments", "benchmarks")
      for p in sorted((root / d).glob("*.py"))
      if p.name not in ("__init__.py", "common.py")
  ]


def test_every_script_takes_one_config_and_is_thin():
  """Every script reads one ``--config`` (``experiments.common.define_config`` or
  ``run_config_app``; the main job: its CLI's), defines no flag of its own, and the experiment scripts are entry points
  of about 30 lines of code (docstring aside) that call the library."""
  bad = []
  for p in _scripts():
    tree = ast.parse(p.read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | {
        n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
    }
    imported = {
        a.name
        for n in ast.walk(tree)
        if isinstance(n, (ast.Import, ast.ImportFrom))
        for a in n.names
    } | {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    if (
        "argparse" in imported
        or any(x.startswith("DEFINE") for x in names)
        or "config_flags" in imported
    ):
      bad.append(f"{p.name}: flags of its own (argparse, absl DEFINE_*, config_flags)")
    if (
        not {"define_config", "run_config_app"} & names
        and "superedge_jax.pipeline.cli" not in imported
    ):
      bad.append(f"{p.name}: no --config (experiments.common.define_config / run_config_app)")
    if p.parent.name == "experiments":
      first = tree.body[0]
      skip = (
          first.end_lineno
          if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
          else 0
      )
      code = [l for l in p.read_text().splitlines()[skip:] if l.strip()]
      if len(code) > 32:
        bad.append(f"{p.name}: {len(code)} lines of code")
  assert not bad, "\n".join(bad)


def test_each_module_alias_means_one_module_everywhere():
  """``import x as A`` / ``from p import x as A``: one alias, one module, across the package,
  the scripts and the tests."""
  root = PKG.parent
  seen = {}
  for p in [*PKG.rglob("*.py"), *_scripts(), *sorted((root / "tests").glob("*.py"))]:
    for node in ast.walk(ast.parse(p.read_text())):
      if isinstance(node, (ast.Import, ast.ImportFrom)):
        for a in node.names:
          if a.asname and a.asname != a.name:
            full = f"{node.module}.{a.name}" if isinstance(node, ast.ImportFrom) else a.name
            seen.setdefault(a.asname, {}).setdefault(full, p.name)
  clash = {k: v for k, v in seen.items() if len(v) > 1}
  assert not clash, clash


# the community's own short names; every other alias reads as a word (``lidar``, ``sim_terrain``)
CONVENTIONAL_ALIASES = {"np", "jnp", "nn", "plt", "ocp", "mpimg", "skm"}


def test_module_aliases_read_as_words():
  """No capital-letter or one-letter module aliases (``T``, ``ED``, ``TRN``): a call site reads
  ``terrain.height_at`` / ``perception_edges.edge_frame`` without a look-up, as Brax and MuJoCo
  Playground write it."""
  root = PKG.parent
  bad = []
  for p in [*PKG.rglob("*.py"), *_scripts(), *sorted((root / "tests").glob("*.py"))]:
    for node in ast.walk(ast.parse(p.read_text())):
      if isinstance(node, (ast.Import, ast.ImportFrom)):
        for a in node.names:
          name = a.asname
          if (
              name
              and name not in CONVENTIONAL_ALIASES
              and not (name.islower() and len(name) >= 3 and name.replace("_", "").isalnum())
          ):
            bad.append(f"{p.relative_to(root)}:{node.lineno}: as {name}")
  assert not bad, "\n".join(bad)


def test_importing_the_package_starts_no_jax_backend():
  """No module computes with JAX at import (a module-level ``jnp`` value starts the backend),
  so that a script can still call ``jax.distributed.initialize`` after its imports and its
  config file (``experiments/configs/collect.py`` imports the presets)."""
  mods = [m for _, m in _modules() if not m.endswith("__main__")]
  code = (
      "import importlib, sys\nfrom jax._src import xla_bridge as xb\n"
      f"for m in {mods!r}:\n  importlib.import_module(m)\n  assert not xb._backends, m\n"
      "import experiments.common\nassert not xb._backends"
  )
  r = subprocess.run(
      [sys.executable, "-c", code],
      capture_output=True,
      text=True,
      cwd=PKG.parent,
      env=dict(os.environ, JAX_PLATFORMS="cpu"),
  )
  assert r.returncode == 0, r.stderr[-800:]


def test_code_is_formatted():
  """The package, scripts and tests are as pyink formats them (``[tool.pyink]`` in
  pyproject.toml: 2-space indents, 100 columns); ``pyink .`` applies it."""
  root = PKG.parent
  paths = [
      str(root / d)
      for d in ("superedge_jax", "superedge_studies", "experiments", "benchmarks", "tests")
  ]
  r = subprocess.run(
      [sys.executable, "-m", "pyink", "--check", "--quiet", *paths],
      capture_output=True,
      text=True,
      cwd=root,
  )
  assert r.returncode == 0, (r.stdout + r.stderr)[-2000:]
