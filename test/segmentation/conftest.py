"""Make the cores importable without installing the packages (src/* on sys.path)."""

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]
for _pkg in sorted((_ROOT / "src").iterdir()):
    if _pkg.is_dir() and (_pkg / _pkg.name).is_dir() and str(_pkg) not in sys.path:
        sys.path.insert(0, str(_pkg))
