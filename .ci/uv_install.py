"""Install the project into a virtual environment with uv, reading pip's own configuration (``make install``).

uv installs the same requirements as ``pip install -e '.[dev]'`` about twice as fast on a fresh machine: it
downloads and unpacks in parallel, and torch 2.14.1 comes with ~4 GB of CUDA wheels. uv does not read pip's
configuration, so the index, extra indexes, find-links, constraint files and certificate bundle pip would use
(``pip config list``: its files and ``PIP_*`` variables) are passed on, and pip's pick of the best version across
all indexes is kept (``--index-strategy unsafe-best-match``). Any failure exits non-zero and the Makefile
installs with pip instead.

    python .ci/uv_install.py VENV EXTRAS        e.g. .ci/uv_install.py .venv dev
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

#: pip configuration keys and the uv flag each becomes (values may list several, space-separated).
FLAGS = {
    "index-url": "--index-url",
    "extra-index-url": "--extra-index-url",
    "find-links": "--find-links",
    "constraint": "--constraint",
}


def pip_config(pip: Path) -> dict[str, list[str]]:
    """``key -> values`` of ``pip config list`` (every scope: files, then ``PIP_*`` variables)."""
    out = subprocess.run([str(pip), "config", "list"], capture_output=True, text=True, check=True).stdout
    conf: dict[str, list[str]] = {}
    for line in out.splitlines():
        m = re.match(r"^[^.]*\.([\w-]+)='(.*)'$", line.strip())
        if m:
            values = conf.setdefault(m.group(1), [])
            values += [v for v in m.group(2).split() if v not in values]
    return conf


def main() -> int:
    venv, extras = Path(sys.argv[1]), sys.argv[2]
    bin_dir = venv / "bin"
    subprocess.run([str(bin_dir / "pip"), "install", "--quiet", "uv"], check=True)
    conf = pip_config(bin_dir / "pip")
    args = [str(bin_dir / "uv"), "pip", "install", "--quiet", "--python", str(bin_dir / "python")]
    args += ["--index-strategy", "unsafe-best-match", "-e", f".[{extras}]"]
    for key, flag in FLAGS.items():
        for value in conf.get(key, []):
            args += [flag, value]
    env = dict(os.environ)
    if conf.get("cert"):
        env.setdefault("SSL_CERT_FILE", conf["cert"][0])
    timeout = conf.get("timeout") or conf.get("default-timeout")
    if timeout:
        env.setdefault("UV_HTTP_TIMEOUT", timeout[0])
    return subprocess.run(args, env=env).returncode


if __name__ == "__main__":
    sys.exit(main())
