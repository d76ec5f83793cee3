"""The anomaly classes of the kitting task, defined once (paper, Sec. V; WC from Exp. 4).

=====  ===================  ===================================================
label  name                 what happens
=====  ===================  ===================================================
HC     ``human_collision``  the co-worker bumps into the arm or the held object
TC     ``tool_collision``   the gripper hits an object while approaching a pick
OS     ``object_slip``      the held object slips out of the gripper
NO     ``no_object``        the pick closes on nothing (object gone or knocked)
WC     ``wall_collision``   the arm or the held object hits a wall of the box
=====  ===================  ===================================================

Quote ``"NO"`` in YAML: YAML 1.1 reads a bare NO as false.
"""

__all__ = ["ANOMALY_LABELS", "LABEL_NAMES", "LABEL_MEANINGS"]

#: the anomaly labels, in the paper's order
ANOMALY_LABELS = ("HC", "TC", "OS", "NO", "WC")

#: label -> snake_case name (also accepted as a label spelling in label files)
LABEL_NAMES = {"HC": "human_collision", "TC": "tool_collision", "OS": "object_slip",
               "NO": "no_object", "WC": "wall_collision"}

#: label -> one-line meaning
LABEL_MEANINGS = {
    "HC": "human collision: the co-worker bumps into the arm or the held object",
    "TC": "tool collision: the gripper hits an object while approaching a pick",
    "OS": "object slip: the held object slips out of the gripper",
    "NO": "no object: the pick closes on nothing",
    "WC": "wall collision: the arm or the held object hits a wall of the box",
}
