import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for package in ("salt_common", "salt_ui"):
    path = str(ROOT / "src" / package)
    if path not in sys.path:
        sys.path.insert(0, path)
sys.path.insert(0, str(Path(__file__).resolve().parent))
