"""Tracking real-time factors: ``python benchmarks/bench_track.py [OUT.json]`` (same as ``biodyn bench track --json``)."""
import sys

from biodyn.bench.track import run

if __name__ == "__main__":
    run(json_path=sys.argv[1] if len(sys.argv) > 1 else "bench_track.json")
