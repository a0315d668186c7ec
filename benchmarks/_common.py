"""Shared helpers for the benchmark scripts: machine description, tables, JSON output."""
from __future__ import annotations

import glob
import json
import os
import platform
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, Python {platform.python_version()}"


def cpp_binary(name: str) -> Path:
    """A benchmark executable built by `make build` in the scikit-build tree."""
    hits = sorted(glob.glob(str(REPO / "build" / "*" / "cpp" / "tests" / name)))
    if not hits:
        raise SystemExit(f"C++ benchmark '{name}' not built: run `make build` first")
    return Path(hits[0])


def run_cpp_json(name: str, *args: str) -> dict:
    out = subprocess.run([str(cpp_binary(name)), *args], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def print_table(title: str, header: list[str], rows: list[list]) -> None:
    try:
        from rich.console import Console
        from rich.table import Table

        t = Table(*header, title=title)
        for r in rows:
            t.add_row(*[f"{x:.3f}" if isinstance(x, float) else str(x) for x in r])
        Console(width=120).print(t)
    except ImportError:  # pragma: no cover
        print(title)
        print(" | ".join(header))
        for r in rows:
            print(" | ".join(str(x) for x in r))


def write_json(path: str | None, payload: dict) -> None:
    if not path:
        return
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    tmp.replace(p)
    print(f"wrote {p}")
