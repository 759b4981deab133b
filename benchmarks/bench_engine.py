"""Pinocchio-engine benchmark: ``python benchmarks/bench_engine.py [OUT.json]`` (same as ``biodyn bench engine --json``)."""
import sys

from biodyn.bench.engine import run

if __name__ == "__main__":
    run(json_path=sys.argv[1] if len(sys.argv) > 1 else "bench_engine.json")
