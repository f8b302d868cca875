"""colcon's ament_python build type calls setup.py; everything is declared in pyproject.toml."""

from setuptools import setup

setup()
