import sys
from pathlib import Path

# the slow references (tests/reference.py and the naive_*.py files) import as top-level modules
sys.path.insert(0, str(Path(__file__).parent))

# property-based tests: a bounded example count in CI (HYPOTHESIS_PROFILE=ci), more when asked
try:
    import os

    from hypothesis import settings

    settings.register_profile("ci", max_examples=40, deadline=None, derandomize=True, print_blob=True)
    settings.register_profile("dev", max_examples=100, deadline=None)
    settings.register_profile("deep", max_examples=2000, deadline=None)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
except ImportError:  # hypothesis is in the test extra; the property tests skip without it
    pass
