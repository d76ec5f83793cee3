"""Route the libraries' Python logging and SMACH's loggers to rosout."""

import logging

import rospy
import smach

__all__ = ["bridge_logging"]


class _RosHandler(logging.Handler):
    def emit(self, record):
        msg = self.format(record)
        if record.levelno >= logging.ERROR:
            rospy.logerr(msg)
        elif record.levelno >= logging.WARNING:
            rospy.logwarn(msg)
        elif record.levelno >= logging.INFO:
            rospy.loginfo(msg)
        else:
            rospy.logdebug(msg)


def bridge_logging(level=logging.INFO):
    root = logging.getLogger("smach_recovery")
    if not any(isinstance(h, _RosHandler) for h in root.handlers):
        root.addHandler(_RosHandler())
    root.setLevel(level)
    root.propagate = False
    smach.set_loggers(rospy.loginfo, rospy.logwarn, rospy.logdebug, rospy.logerr)
    smach.set_shutdown_check(rospy.is_shutdown)
