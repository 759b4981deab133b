"""Matrix-R vs Pinocchio cost: ``python benchmarks/bench_matrix_r.py [OUT.json]`` (same as ``biodyn bench matrix-r``)."""
import sys

from biodyn.bench.matrix_r import run

if __name__ == "__main__":
    run(json_path=sys.argv[1] if len(sys.argv) > 1 else "bench_matrix_r.json")
