"""The launch-XML helper of the benchmarks and fixture tools (no ROS needed)."""

import xml.dom.minidom

from smach_recovery.ros.launching import include_launch


def test_include_launch_writes_one_escaped_arg_per_keyword():
    x = include_launch("kitting_demo.launch", skills_dir='/a/b "c" & d', seed=3)
    doc = xml.dom.minidom.parseString(x)
    inc = doc.documentElement
    assert inc.tagName == "include"
    assert inc.getAttribute("file") == "$(find smach_recovery)/launch/kitting_demo.launch"
    args = {a.getAttribute("name"): a.getAttribute("value") for a in inc.getElementsByTagName("arg")}
    assert args == {"skills_dir": '/a/b "c" & d', "seed": "3"}
