"""Batch speed-up benchmark: ``python benchmarks/bench_batch.py [OUT.json]`` (same as ``biodyn bench batch --json``)."""
import sys

from biodyn.bench.batch import run

if __name__ == "__main__":
    run(json_path=sys.argv[1] if len(sys.argv) > 1 else "bench_batch.json")
