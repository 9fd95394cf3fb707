"""Run every benchmark module and write ``docs/benchmarks.md`` from the results.

Each module under ``bench/`` named in ``MODULES`` exposes ``run() -> list[str]``: Markdown
lines (a heading, then a table) with the numbers it measured in this run. Each module runs
in a fresh process, so one benchmark's thread pools and memory cannot skew the next (the
detect benchmark ran at 13.9 frames/s after the network benchmark in one process, 17.1
alone). Timings are never asserted here or in tests; they are reported.
"""

from __future__ import annotations

import importlib
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

# Registered benchmark modules, in pipeline order.
MODULES: tuple[str, ...] = (
    "nets",
    "detect",
    "people",
    "body",
    "records",
    "render",
    "fit",
    "refine",
    "export",
    "evaluate",
    "pipeline",
    "real",
    "timeline",
)


def machine_lines() -> list[str]:
    import os

    import onnxruntime

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()
    return [
        f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        f"- load average at the start (1, 5, 15 min): {load[0]:.1f}, {load[1]:.1f}, "
        f"{load[2]:.1f}; above the core count, other jobs shared the machine and absolute "
        "times are inflated (ratios come from alternating runs in the same run)",
        f"- machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
        f"- python {platform.python_version()}, numpy {np.__version__}, "
        f"onnxruntime {onnxruntime.__version__}",
    ]


_MARK = "\n@@bench-lines@@"  # precedes a child's JSON lines on its stdout


def run_isolated(name: str) -> list[str]:
    """``bench.<name>.run()`` in a child process (``python -m bench --child NAME``)."""
    out = subprocess.run(
        [sys.executable, "-m", "bench", "--child", name],
        check=True,
        stdout=subprocess.PIPE,
        text=True,
    ).stdout
    return json.loads(out.rsplit(_MARK, 1)[1])


def main(argv: list[str]) -> int:
    if argv[:1] == ["--child"]:
        lines = importlib.import_module(f"bench.{argv[1]}").run()
        sys.stdout.write(_MARK + json.dumps(lines))
        return 0
    wanted = set(argv) or set(MODULES)
    out = ["# Benchmarks", "", "Written by `make bench` (bench/__main__.py); do not edit.", ""]
    out += machine_lines() + [""]
    for name in MODULES:
        if name not in wanted:
            continue
        print(f"== {name}", flush=True)
        lines = run_isolated(name)
        print("\n".join(lines), flush=True)
        out += lines + [""]
    Path("docs").mkdir(exist_ok=True)
    Path("docs/benchmarks.md").write_text("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
