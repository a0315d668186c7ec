"""The `mbcd` entry point turns usage errors into one line and exit code 2, not a traceback."""
from __future__ import annotations

import subprocess
import sys


def test_unknown_option_is_a_one_line_usage_error():
    r = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "info", "--bogus"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "No such option: --bogus" in r.stderr
    assert "Traceback" not in r.stderr


def test_missing_required_option_names_it():
    r = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "validate"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "--model" in r.stderr and "Traceback" not in r.stderr
