# Used by catkin_python_setup(); do not call directly.
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=[
        "smach_recovery",
        "smach_recovery.cli",
        "smach_recovery.hmm",
        "smach_recovery.ros",
        "smach_recovery.sim",
        "smach_recovery.skills",
        "smach_recovery.task",
    ],
    package_dir={"": "src"},
))
