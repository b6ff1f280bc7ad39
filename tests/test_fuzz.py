"""A bounded run of the reader fuzzing (tests/fuzz_readers.py) in its own process: a crash, a
hang or an allocation past its 2 GiB allowance fails the test, as an unnamed exception does."""

import subprocess
import sys
from pathlib import Path


def test_readers_survive_truncation_bit_flips_and_random_headers():
    script = Path(__file__).with_name("fuzz_readers.py")
    done = subprocess.run([sys.executable, str(script), "30"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-4000:])
    assert "FUZZ OK" in done.stdout and done.stdout.count("fuzzed ") == 16
