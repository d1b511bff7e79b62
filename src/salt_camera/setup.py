"""For colcon, whose ament_python build runs setup.py: the metadata is in pyproject.toml, colcon's part in setup.cfg."""
from setuptools import setup

setup()
