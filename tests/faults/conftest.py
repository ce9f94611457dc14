"""The fault suite imports its harness and table as top-level modules (like tests/waiting.py)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
