import sys
from pathlib import Path

# The packet encoder lives beside the tests (test-side ground truth, not driver code).
sys.path.insert(0, str(Path(__file__).parent))
