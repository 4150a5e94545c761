import sys
from pathlib import Path

# Lets `pytest tests/sb3` import srcp_sb3 from the checkout without an editable install.
_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
