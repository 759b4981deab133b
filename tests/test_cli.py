import subprocess
import sys


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "biodyn.cli", "--help"], capture_output=True, text=True, check=True).stdout
    for cmd in ("reproduce", "bench"):
        assert cmd in out
