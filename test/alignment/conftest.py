"""Make the alignment core importable without installing the packages."""

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]
for _pkg in ("salt_common", "salt_alignment"):
    _path = str(_ROOT / "src" / _pkg)
    if _path not in sys.path:
        sys.path.insert(0, _path)
