"""Make salt_common, salt_ground and salt_aggregation importable before the editable install."""

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]
for _package in ("salt_common", "salt_ground", "salt_aggregation"):
    _path = str(_ROOT / "src" / _package)
    if _path not in sys.path:
        sys.path.insert(0, _path)
