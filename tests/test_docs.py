"""The documentation site (``docs/``, ``mkdocs.yml``): its generated config reference lists every key of every
config group, every ``benchmarks/results`` path that README.md and the docs name exists, the results index is
what ``benchmarks/results_index.py`` writes, the version is one number, and (slow) ``mkdocs build --strict``
passes."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import tomllib
import typing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "hooks"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import gen_pages  # noqa: E402
import results_index  # noqa: E402

from rsac_rl import configs  # noqa: E402


def _leaf_keys(schema: type, prefix: str = "") -> set[str]:
    hints = typing.get_type_hints(schema)
    out: set[str] = set()
    for f in dataclasses.fields(schema):
        if dataclasses.is_dataclass(hints[f.name]):
            out |= _leaf_keys(hints[f.name], f"{prefix}{f.name}.")
        else:
            out.add(prefix + f.name)
    return out


@pytest.fixture(scope="module")
def config_page() -> str:
    return gen_pages.config_reference()


def test_config_reference_lists_every_key_of_every_group(config_page: str) -> None:
    keys_part = config_page.split("## Groups and their options")[0]
    listed = set(re.findall(r"^\| `([\w.]+)` \|", keys_part, flags=re.M))
    expected = _leaf_keys(configs.Config) - {"algo"}  # algo is SACConfig or DQNConfig, by the group
    expected |= {f"algo.{k}" for k in _leaf_keys(configs.SACConfig) | _leaf_keys(configs.DQNConfig)}
    assert not expected - listed, f"keys missing from the config reference: {sorted(expected - listed)}"
    assert not listed - expected, f"keys in the config reference that no schema has: {sorted(listed - expected)}"
    for group in ("env", "model", "sac", "dqn"):  # each group schema is one table, under the group's name
        schema = configs.GROUP_SCHEMAS[group]
        assert f"`rsac_rl.configs.{schema.__name__}`" in config_page


def test_config_reference_has_the_composed_values_and_yaml_comments(config_page: str) -> None:
    row = next(line for line in config_page.splitlines() if line.startswith("| `algo.n_step` |") and "`5`" in line)
    assert "`algo=rsac`" in config_page and "multi-step TD" in row
    for group in ("env", "model", "algo", "experiment", "arm"):
        for option in (configs.conf_dir() / group).glob("*.yaml"):
            assert f"| `{group}` | `{option.stem}` |" in config_page


_PATH = re.compile(r"benchmarks/results/[\w./-]*[\w/]")
_NAME = re.compile(r"`([a-z][\w-]*_[0-9a-f]{7}[\w-]*(?:\.jsonl?|/))`")


def _named_result_paths() -> dict[str, set[str]]:
    """``path -> files that name it``: every ``benchmarks/results/...`` path and every bare result file name
    (``train_main_280ba4b.json``) in README.md and docs/."""
    found: dict[str, set[str]] = {}
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        text = doc.read_text()
        for m in _PATH.finditer(text):
            if text[m.end() : m.end() + 1] in "{<*":  # a pattern such as results/<grid>_5seeds_.../
                continue
            found.setdefault(m.group(0).rstrip("/."), set()).add(doc.name)
        for m in _NAME.finditer(text):
            found.setdefault(f"benchmarks/results/{m.group(1).rstrip('/')}", set()).add(doc.name)
    return found


def test_every_results_path_named_in_readme_and_docs_exists() -> None:
    named = _named_result_paths()
    assert len(named) > 20
    missing = {p: sorted(where) for p, where in named.items() if not (ROOT / p).exists()}
    assert not missing, f"paths named in README.md / docs/ that do not exist: {missing}"


def test_results_index_is_generated_and_lists_every_entry() -> None:
    text = results_index.index_text()
    for entry in (ROOT / "benchmarks" / "results").iterdir():
        if entry.name != "INDEX.md":
            assert f"[`{entry.name}" in text
    on_disk = (ROOT / "benchmarks" / "results" / "INDEX.md").read_text()
    assert on_disk == text, "benchmarks/results/INDEX.md is out of date: run python benchmarks/results_index.py"


def test_one_version_in_package_pyproject_and_changelog() -> None:
    import rsac_rl

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\]", (ROOT / "CHANGELOG.md").read_text(), flags=re.M)
    assert project["version"] == rsac_rl.__version__ == released[0]


def test_readme_is_short_and_names_no_commit() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    hashes = [h for h in re.findall(r"\b[0-9a-f]{7,40}\b", text) if not h.isdigit() and re.search(r"[a-f]", h)]
    assert not hashes, f"commit hashes in README.md (they belong in CHANGELOG.md and the results index): {hashes}"


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs", reason="the docs extra: pip install -e '.[docs]' (make docs / make test-slow)")
    pytest.importorskip("mkdocstrings")
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-4000:]
    pages = ("index.html", "reference/config/index.html", "reference/cli/index.html", "results/paper-tables/index.html")
    for page in pages:
        assert (tmp_path / "site" / page).is_file(), page
    assert "algo.n_step" in (tmp_path / "site" / "reference/config/index.html").read_text()
