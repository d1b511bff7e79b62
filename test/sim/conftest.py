"""Make the suite runnable before the editable install (PYTHONPATH=src/salt_common:src/salt_sim)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for package in ("salt_sim", "salt_common"):
    path = str(ROOT / "src" / package)
    if path not in sys.path:
        sys.path.insert(0, path)
