import sys
from pathlib import Path

# the slow references (tests/reference.py and the naive_*.py files) import as top-level modules
sys.path.insert(0, str(Path(__file__).parent))
