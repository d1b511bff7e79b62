"""Shared test set-up: every ROS process of the tests stays on loopback."""

import os
import sys
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))  # shared helpers (ros_helpers)
# The suite also runs before the editable install (fresh checkout, plain PYTHONPATH).
for package in sorted((ROOT / "src").glob("*/pyproject.toml")):
    if str(package.parent) not in sys.path:
        sys.path.insert(0, str(package.parent))
