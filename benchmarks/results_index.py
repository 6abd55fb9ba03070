"""Write ``benchmarks/results/INDEX.md``: every entry of ``benchmarks/results/`` (a JSON file or a result folder)
with what it is, the command behind it, its commit, the date it was committed and the machine it ran on.

Everything comes from the entries themselves, never by hand: the JSON's ``benchmark`` / ``command`` /
``overrides`` / ``commit`` / ``cpu`` / ``machine`` fields, a folder's ``README.md`` first line, the commit in
the name (``<name>_<commit>[_suffix]``), and ``git log`` for the date the entry was first committed.

    python benchmarks/results_index.py            # rewrite benchmarks/results/INDEX.md
    python benchmarks/results_index.py --check    # exit 1 when INDEX.md is not what this script writes
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
INDEX = RESULTS / "INDEX.md"
_HASH = re.compile(r"(?<![0-9a-z])[0-9a-f]{7,40}(?![0-9a-z])")
_SECOND = ("second_machine",)


def _first_dates() -> dict[str, str]:
    """``entry name -> date (YYYY-MM-DD)`` of the first commit that added something under it (one git call)."""
    try:
        out = subprocess.run(
            ["git", "log", "--reverse", "--format=@%cs", "--name-only", "--", "benchmarks/results"],
            capture_output=True,
            text=True,
            cwd=ROOT,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    dates: dict[str, str] = {}
    date = ""
    for line in out.splitlines():
        if line.startswith("@"):
            date = line[1:]
        elif line.startswith("benchmarks/results/"):
            name = line.split("/")[2]
            dates.setdefault(name, date)
    return dates


def _json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _jsons(entry: Path) -> list[dict]:
    if entry.is_file():
        return [_json(entry)] if entry.suffix == ".json" else []
    return [_json(p) for p in sorted(entry.rglob("*.json"))[:20]]


def _readme_line(entry: Path) -> str:
    readme = entry / "README.md"
    if not entry.is_dir() or not readme.is_file():
        return ""
    for line in readme.read_text().splitlines():
        if line.strip():
            return line.lstrip("# ").strip()
    return ""


def describe(entry: Path) -> dict[str, str]:
    """``what``, ``command``, ``commit``, ``machine`` of one entry (empty where the entry does not say)."""
    datas = [d for d in _jsons(entry) if d]
    first = next((d for d in datas if "benchmark" in d), datas[0] if datas else {})
    stem = entry.name.removesuffix(".json").removesuffix(".jsonl")
    benchmarks = sorted({str(d["benchmark"]) for d in datas if d.get("benchmark")})
    if entry.is_dir():
        report = _json(entry / "report.json")
        grids = ", ".join(report.get("experiments", {})) or ", ".join(
            sorted({str(a.get("experiment")) for a in report.get("arms", []) if a.get("experiment")})
        )
        parts = [f"rsac-report of {grids or 'a sweep'}"] if report else []
        what = _readme_line(entry) or "; ".join(parts + benchmarks)
        cmds = ["rsac-report SWEEP_DIR"] if report else []
        cmds += [f"python benchmarks/{b}.py" for b in benchmarks if (ROOT / "benchmarks" / f"{b}.py").is_file()]
        command = "; ".join(cmds)
    else:
        what = ", ".join(benchmarks)
        command = first.get("command") or ""
        if not command and first.get("benchmark"):
            script = ROOT / "benchmarks" / f"{first['benchmark']}.py"
            over = [o for o in first.get("overrides") or [] if isinstance(o, str)]
            if script.is_file():
                command = f"python benchmarks/{first['benchmark']}.py" + "".join(f" {o}" for o in over)
    commit = str(first.get("commit") or "")
    named = _HASH.findall(stem)
    if not commit and named:
        commit = " vs ".join(named) if "_vs_" in stem else named[-1]
    machine = str(first.get("cpu") or next((d["cpu"] for d in datas if d.get("cpu")), ""))
    if not machine and any(s in stem for s in _SECOND):
        machine = "second machine"
    cores = first.get("cores")
    if machine and cores:
        machine += f", {cores} cores"
    if "dirty" in stem or first.get("dirty"):
        commit += " (uncommitted changes)"
    return {"what": what, "command": command, "commit": commit, "machine": machine}


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def index_text() -> str:
    dates = _first_dates()
    today = datetime.date.today().isoformat()  # an entry not committed yet: it will be, today
    entries = sorted(p for p in RESULTS.iterdir() if p.name != INDEX.name and not p.name.startswith("."))
    lines = [
        "# benchmarks/results: index",
        "",
        "Generated by `python benchmarks/results_index.py` (do not edit by hand): one row per file or folder,",
        "with what it is, the command behind it, the commit it measured, the date it was committed and the",
        "machine it ran on, each as far as the entry itself says (empty: it does not). Machines: both are 2-core",
        'x86_64 boxes; "second machine" is the AMD EPYC one. `make bench` writes `<benchmark>_<commit>.json`.',
        "",
        f"{len(entries)} entries.",
        "",
        "| entry | what | command | commit | date | machine |",
        "|---|---|---|---|---|---|",
    ]
    for entry in entries:
        d = describe(entry)
        name = entry.name + ("/" if entry.is_dir() else "")
        cmd = f"`{_cell(d['command'])}`" if d["command"] else ""
        lines.append(
            f"| [`{name}`]({entry.name}) | {_cell(d['what'])} | {cmd} | {_cell(d['commit'])} | "
            f"{dates.get(entry.name, today)} | {_cell(d['machine'])} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 when INDEX.md is out of date")
    args = parser.parse_args()
    text = index_text()
    if args.check:
        ok = INDEX.is_file() and INDEX.read_text() == text
        print("INDEX.md is up to date" if ok else "INDEX.md is out of date: run python benchmarks/results_index.py")
        return 0 if ok else 1
    INDEX.write_text(text)
    print(f"wrote {INDEX.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
