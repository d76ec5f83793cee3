"""Reading recordings (real rosbags) into arrays; needs the rosbag library, not a roscore."""

import math

import numpy as np
import rosbag

from ..errors import DataError, ModelFileError
from . import names

__all__ = ["read_endpoint_and_tags", "read_endpoint", "read_gripper_width"]


def _open(path):
    """The bag at ``path`` for reading; ModelFileError naming it when it cannot be opened."""
    try:
        return rosbag.Bag(path, "r")
    except (OSError, rosbag.ROSBagException) as exc:
        raise ModelFileError(f"cannot open bag {path}: {exc}") from None


def read_endpoint_and_tags(path, endpoint_topic=names.ENDPOINT_STATE, tag_topic=names.SKILL_TAG):
    """(stamps (N,), poses (N,7), tag_stamps (M,), tags (M,)) from a bag, by header stamp."""
    bag = _open(path)
    stamps, poses, tag_stamps, tags = [], [], [], []
    with bag:
        info = bag.get_type_and_topic_info().topics
        for topic in (endpoint_topic, tag_topic):
            if topic not in info:
                raise DataError(f"bag {path} has no topic {topic}; it has {sorted(info)}")
        for topic, msg, _t in bag.read_messages(topics=[endpoint_topic, tag_topic]):
            if topic == endpoint_topic:
                p, q = msg.pose.position, msg.pose.orientation
                stamps.append(msg.header.stamp.to_sec())
                poses.append((p.x, p.y, p.z, q.w, q.x, q.y, q.z))
            else:
                tag_stamps.append(msg.header.stamp.to_sec())
                tags.append(msg.tag)
    order = np.argsort(stamps, kind="stable")
    return (np.asarray(stamps)[order], np.asarray(poses, dtype=float).reshape(-1, 7)[order],
            np.asarray(tag_stamps), np.asarray(tags, dtype=int))


def read_endpoint(path, endpoint_topic=names.ENDPOINT_STATE):
    """(stamps (N,), poses (N,7)) of the endpoint state in a bag, by header stamp (a
    demonstration bag: no skill tags needed)."""
    bag = _open(path)
    stamps, poses = [], []
    with bag:
        if endpoint_topic not in bag.get_type_and_topic_info().topics:
            raise DataError(f"bag {path} has no topic {endpoint_topic}")
        for _topic, msg, _t in bag.read_messages(topics=[endpoint_topic]):
            p, q = msg.pose.position, msg.pose.orientation
            stamps.append(msg.header.stamp.to_sec())
            poses.append((p.x, p.y, p.z, q.w, q.x, q.y, q.z))
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps)[order], np.asarray(poses, dtype=float).reshape(-1, 7)[order]


def read_gripper_width(path, topic=names.GRIPPER_STATE):
    """The gripper opening (m) of the last gripper state in a bag by header stamp (a
    demonstration: how far the operator held the fingers open at its end), or None when the bag
    has no gripper state."""
    bag = _open(path)
    last = None
    with bag:
        if topic not in bag.get_type_and_topic_info().topics:
            return None
        for _topic, msg, _t in bag.read_messages(topics=[topic]):
            stamp = msg.header.stamp.to_sec()
            if math.isfinite(msg.width) and (last is None or stamp >= last[0]):
                last = (stamp, float(msg.width))
    return None if last is None else last[1]
