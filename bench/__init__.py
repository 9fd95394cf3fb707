"""Benchmarks (``make bench``): one module per stage, each with ``run() -> Section``."""

from __future__ import annotations

import json
import subprocess
import sys


def child_json(module: str, *args: str, env: dict[str, str] | None = None) -> dict:
    """Run ``python -m bench.<module> ARGS`` in a process of its own (its own peak memory,
    threads and imports) and return the JSON object its last line of output holds."""
    cmd = [sys.executable, "-m", f"bench.{module}", *args]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])
