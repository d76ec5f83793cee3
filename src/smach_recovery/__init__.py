"""smach_recovery: introspection and recovery for SMACH manipulation tasks.

The libraries under this package are pure Python (numpy/scipy); only
``smach_recovery.ros`` imports rospy.  Conventions used everywhere:

* A pose is a float array of shape (7,): ``[x, y, z, qw, qx, qy, qz]``
  (position in metres, unit quaternion scalar-first, as in pytransform3d and
  movement_primitives).  ROS messages are x, y, z, w; conversion happens only
  in ``smach_recovery.ros.convert``.
* The world frame is Baxter's ``base`` frame: x forward, y left, z up.
* Times are seconds as floats.
"""

__all__ = ["__version__"]
__version__ = "0.1.0"
