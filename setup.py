# Used by catkin_python_setup(); do not call directly.
# The package list is derived (every directory under src/ holding an __init__.py),
# so a new subpackage cannot be left out of the install space; test/unit/test_packaging.py
# checks that every directory of .py files under src/smach_recovery is in it.
import os

from setuptools import find_packages, setup
from catkin_pkg.python_setup import generate_distutils_setup

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "src")

setup(**generate_distutils_setup(
    packages=sorted(find_packages(SRC)),
    package_dir={"": "src"},
))
