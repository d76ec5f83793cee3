"""Reading a node's configuration: a YAML file (``~config``) overlaid by ``~params``."""

import os

import rospy

from ..config import deep_update, default_config_path, load_yaml
from ..errors import ConfigError

__all__ = ["load_node_config", "private_params"]


def private_params(names):
    """``{name: value}`` of the private parameters ``~name`` that are set (the others left out)."""
    return {name: rospy.get_param("~" + name) for name in names if rospy.has_param("~" + name)}


def load_node_config(default_file, overlay_keys=()):
    """Load ``~config`` (default ``config/<default_file>``), deep-merge the YAML file ``~overlay`` (if
    set) over it, then overlay the private params in ``overlay_keys``.

    Raises ConfigError naming the parameter if a value has the wrong type.
    """
    path = rospy.get_param("~config", default_config_path(default_file))
    if not isinstance(path, str) or not path:
        raise ConfigError(f"~config must be a file path string, got {path!r}")
    data = load_yaml(os.path.expanduser(path))
    overlay = rospy.get_param("~overlay", "")
    if overlay:
        if not isinstance(overlay, str):
            raise ConfigError(f"~overlay must be a file path string, got {overlay!r}")
        data = deep_update(data, load_yaml(os.path.expanduser(overlay)))
    for key in overlay_keys:
        name = "~" + key
        if rospy.has_param(name):
            value = rospy.get_param(name)
            node = data
            parts = key.split("/")
            for part in parts[:-1]:
                node = node.setdefault(part, {})
            node[parts[-1]] = value
    return data, path
