import sys
from pathlib import Path

# The test-side VLP-16 packet encoder (ground truth independent of the driver).
sys.path.insert(0, str(Path(__file__).parent.parent / "drivers" / "vlp16"))
