"""Each stage package exports its stage cores by name (``__all__``), loaded lazily: importing the package
imports none of its modules, and no stage core pulls in rclpy."""

import importlib
import subprocess
import sys

import pytest

STAGE_PACKAGES = ("salt_aggregation", "salt_ground", "salt_alignment", "salt_segmentation")


@pytest.mark.parametrize("package", STAGE_PACKAGES)
def test_every_export_resolves_and_the_package_import_is_lazy(package):
    code = (f"import sys, {package} as p; before = set(sys.modules); "
            "names = sorted(p.__all__); [getattr(p, n) for n in names]; "
            f"print(any(m.startswith('{package}.') for m in before), 'rclpy' in sys.modules, len(names))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "False", "importing the package imported its modules"
    assert out[1] == "False", "a stage core imports rclpy"
    assert int(out[2]) >= 2


def test_an_unknown_name_is_an_attribute_error():
    package = importlib.import_module("salt_ground")
    with pytest.raises(AttributeError, match="no attribute 'GroundSplitNode'"):
        package.GroundSplitNode  # noqa: B018 - the access is the test
