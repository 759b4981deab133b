"""Benchmark: optimal accelerations + ID per frame on the 57-DOF model vs a bare pin.rnea loop and OpenSim.

Usage: .venv/bin/python benchmarks/bench_id.py [OUT.json]   (same as `biodyn bench id --json OUT.json`)
"""
import sys

from biodyn.bench.id import run

if __name__ == "__main__":
    run(json_path=sys.argv[1] if len(sys.argv) > 1 else "bench_id.json")
