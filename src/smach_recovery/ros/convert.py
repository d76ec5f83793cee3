"""Conversions between package arrays (pose = [x y z qw qx qy qz]) and ROS messages."""

import numpy as np
from geometry_msgs.msg import Pose, Transform, Twist, Vector3, Wrench, Quaternion, Point

__all__ = ["pose_to_msg", "msg_to_pose", "transform_to_pose", "pose_to_transform",
           "twist_to_msg", "wrench_to_msg", "msg_to_wrench", "msg_to_twist"]


def pose_to_msg(pose, msg=None):
    msg = msg or Pose()
    msg.position.x, msg.position.y, msg.position.z = float(pose[0]), float(pose[1]), float(pose[2])
    msg.orientation.w = float(pose[3])
    msg.orientation.x, msg.orientation.y, msg.orientation.z = float(pose[4]), float(pose[5]), float(pose[6])
    return msg


def msg_to_pose(msg):
    p, q = msg.position, msg.orientation
    return np.array([p.x, p.y, p.z, q.w, q.x, q.y, q.z])


def transform_to_pose(tf):
    t, q = tf.translation, tf.rotation
    return np.array([t.x, t.y, t.z, q.w, q.x, q.y, q.z])


def pose_to_transform(pose, msg=None):
    msg = msg or Transform()
    msg.translation.x, msg.translation.y, msg.translation.z = float(pose[0]), float(pose[1]), float(pose[2])
    msg.rotation.w = float(pose[3])
    msg.rotation.x, msg.rotation.y, msg.rotation.z = float(pose[4]), float(pose[5]), float(pose[6])
    return msg


def twist_to_msg(tw, msg=None):
    msg = msg or Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = float(tw[0]), float(tw[1]), float(tw[2])
    msg.angular.x, msg.angular.y, msg.angular.z = float(tw[3]), float(tw[4]), float(tw[5])
    return msg


def wrench_to_msg(w, msg=None):
    msg = msg or Wrench()
    msg.force.x, msg.force.y, msg.force.z = float(w[0]), float(w[1]), float(w[2])
    msg.torque.x, msg.torque.y, msg.torque.z = float(w[3]), float(w[4]), float(w[5])
    return msg


def msg_to_wrench(msg):
    f, t = msg.force, msg.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z])


def msg_to_twist(msg):
    l, a = msg.linear, msg.angular
    return np.array([l.x, l.y, l.z, a.x, a.y, a.z])


def stamped_transforms(stamp, parent, poses):
    """``geometry_msgs/TransformStamped`` list: ``parent -> name`` for every (7,) pose of ``poses``."""
    from geometry_msgs.msg import TransformStamped

    out = []
    for name, pose in poses.items():
        tf = TransformStamped()
        tf.header.stamp = stamp
        tf.header.frame_id = parent
        tf.child_frame_id = name
        pose_to_transform(pose, tf.transform)
        out.append(tf)
    return out
