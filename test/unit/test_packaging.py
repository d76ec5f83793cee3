"""The catkin package declares what it installs and what it needs.

* setup.py's package list (catkin_python_setup installs exactly these) is every
  directory of Python files under src/;
* every third-party module imported by src/ or scripts/ has an exec_depend in
  package.xml (a rosdep key), or, for the PyPI-only ones, a line in requirements.txt.

tools/check_install.sh checks the built install space itself.
"""
import ast
import os
import runpy
import sys
import xml.etree.ElementTree as ET
from unittest import mock

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SRC = os.path.join(ROOT, "src")

# imported top-level module -> rosdep key of package.xml (None: PyPI only, in requirements.txt)
DEPENDENCY_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "redis": "python3-redis",
    "matplotlib": "python3-matplotlib",
    "smach": "smach",
    "rospy": "rospy",
    "rosbag": "rosbag",
    "tf2_ros": "tf2_ros",
    "actionlib": "actionlib",
    "actionlib_msgs": "actionlib_msgs",
    "geometry_msgs": "geometry_msgs",
    "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs",
    "std_srvs": "std_srvs",
    "movement_primitives": None,
    "hmmlearn": None,               # PyPI; its scikit-learn is Debian's python3-sklearn
    "mujoco": None,                 # PyPI; the mock Baxter's physics
    "cv2": "python3-opencv",
    "apriltag": "python3-apriltag",   # the AprilTag goal node's detector
    "distributed": "python3-distributed",   # the report's Dask scale-out (experiments/jobs.py)
}
# requirements.txt names of the PyPI-only modules
PYPI_NAMES = {"movement_primitives": "movement-primitives", "hmmlearn": "hmmlearn", "mujoco": "mujoco"}


def _setup_py_packages():
    with mock.patch("setuptools.setup") as setup:
        runpy.run_path(os.path.join(ROOT, "setup.py"))
    return setup.call_args.kwargs["packages"]


def _python_files():
    for base in ("src", "scripts"):
        for d, _, files in os.walk(os.path.join(ROOT, base)):
            for f in files:
                path = os.path.join(d, f)
                if f.endswith(".py") or (base == "scripts" and _is_python_script(path)):
                    yield path


def _is_python_script(path):
    with open(path, "rb") as handle:
        first = handle.readline()
    return first.startswith(b"#!") and b"python" in first


def _third_party_imports():
    found = {}
    for path in _python_files():
        with open(path, encoding="utf-8") as handle:
            tree = ast.parse(handle.read(), path)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "smach_recovery":
                    found.setdefault(top, os.path.relpath(path, ROOT))
    return found


def _package_xml_exec_depends():
    root = ET.parse(os.path.join(ROOT, "package.xml")).getroot()
    return {e.text.strip() for e in root if e.tag in ("exec_depend", "depend")}


def test_setup_py_lists_every_directory_of_python_files():
    packages = _setup_py_packages()
    dirs = sorted(os.path.relpath(d, SRC).replace(os.sep, ".")
                  for d, _, files in os.walk(SRC)
                  if "__pycache__" not in d and any(f.endswith(".py") for f in files))
    assert sorted(packages) == dirs
    for d in dirs:   # find_packages skips a directory without __init__.py: it must have one
        assert os.path.isfile(os.path.join(SRC, *d.split("."), "__init__.py")), d
    assert {"smach_recovery.introspection", "smach_recovery.recovery", "smach_recovery.experiments"} <= set(packages)


def test_every_imported_third_party_module_is_a_declared_dependency():
    imports = _third_party_imports()
    unknown = {m: where for m, where in imports.items() if m not in DEPENDENCY_KEYS}
    assert not unknown, f"imports with no entry in DEPENDENCY_KEYS (add its rosdep key to package.xml): {unknown}"
    declared = _package_xml_exec_depends()
    missing = {m: DEPENDENCY_KEYS[m] for m in imports if DEPENDENCY_KEYS[m] and DEPENDENCY_KEYS[m] not in declared}
    assert not missing, f"package.xml lacks these exec_depends: {missing}"
    with open(os.path.join(ROOT, "requirements.txt")) as handle:
        required = {line.split("==")[0].strip() for line in handle if line.strip() and not line.startswith("#")}
    for module in imports:
        if DEPENDENCY_KEYS[module] is None:
            assert PYPI_NAMES[module] in required, module


def test_package_xml_declares_the_redis_server_the_buffer_starts():
    with open(os.path.join(ROOT, "scripts", "redis_buffer_server")) as handle:
        assert "redis-server" in handle.read()
    assert "redis-server" in _package_xml_exec_depends()


def test_package_xml_is_valid():
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    package = catkin_pkg.parse_package(os.path.join(ROOT, "package.xml"))
    package.validate()
    with mock.patch("setuptools.setup") as setup:
        runpy.run_path(os.path.join(ROOT, "setup.py"))
    assert setup.call_args.kwargs["version"] == package.version
