"""mkdocs hooks (``hooks:`` in ``mkdocs.yml``): add the generated pages of :mod:`gen_pages` to the site at build
time, in memory (nothing is written into ``docs/``, so ``mkdocs serve`` does not rebuild in a loop)."""

from __future__ import annotations

import sys
from pathlib import Path

from mkdocs.structure.files import File

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout's rsac_rl, not an installed one

import gen_pages  # noqa: E402


def on_files(files, config):
    for src_uri, make in gen_pages.PAGES.items():
        files.append(File.generated(config, src_uri, content=make()))
    for src_uri, path in gen_pages.ASSETS.items():
        files.append(File.generated(config, src_uri, abs_src_path=str(gen_pages.ROOT / path)))
    return files
