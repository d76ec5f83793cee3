"""Kinesthetic teaching through the task graph itself.

:class:`TeacherSkills` looks like a skill library, but each "skill" it hands
out is a fresh demonstration by a (scripted) teacher.  Running the ordinary
kitting machine with it makes the teacher perform every node once, with the
same goal rules, gripper actions and skill tags as autonomous execution — so
the recording segments cleanly by tag and the learned DMPs match the nodes.
"""

__all__ = ["TeacherSkills", "teaching_runtime", "learn_skills_from_recording", "TEACHING_CYCLES"]

from ..errors import DataError


class _DemonstratedSkill:
    def __init__(self, teacher, name, context):
        self.teacher = teacher
        self.name = name
        self.context = context
        self.duration = 1.0          # nominal only: the teacher chooses its own timing

    def generate(self, start, goal, duration=None, dt=0.01):
        return self.teacher.demonstrate(self.name, start, goal, **self.context)


class TeacherSkills:
    """A skill source whose skills are the teacher's demonstrations."""

    def __init__(self, teacher, skill_names, context=None):
        self.teacher = teacher
        self._names = list(skill_names)
        self.context = dict(context or {})

    def names(self):
        return list(self._names)

    def load(self, name):
        if name not in self._names:
            raise KeyError(f"the teacher has no demonstration for skill {name!r}; it knows {self._names}")
        return _DemonstratedSkill(self.teacher, name, self.context)


def learn_skills_from_recording(stamps, poses, tag_stamps, tags, graph, library, source=None,
                                **learn_kwargs):
    """Learn one DMP per node from a tagged recording (the latest demonstration of each).

    ``tags`` announce the active node id (0 idle); each tag's segment of the
    end-effector poses becomes that node's skill, saved in ``library``.
    Returns a list of (skill name, node id, samples, seconds, reproduction error dict).
    Raises DataError (and saves nothing) if any node of ``graph`` lacks a demonstration.
    """
    from ..skills import CartesianSkill
    from ..skills.demonstration import segment_by_tag

    segments = segment_by_tag(stamps, poses, tag_stamps, tags, first_motion_only=True)
    learned, report = [], []
    for tag, demos in sorted(segments.items()):
        spec = graph.node(int(tag))
        times, demo = demos[-1]
        times = times - times[0]
        skill = CartesianSkill.learn(spec.skill, times, demo, **learn_kwargs)
        learned.append(skill)
        report.append((spec.skill, spec.node_id, len(times), float(times[-1]),
                       skill.reproduction_error(times, demo)))
    missing = sorted({s.skill for s in graph.nodes.values()} - {k.name for k in learned})
    if missing:   # save nothing: a library missing skills would only fail later, on the robot
        raise DataError(f"the recording{' ' + str(source) if source else ''} holds no demonstration for "
                        f"{missing} (tags seen: {sorted(int(t) for t in segments)})")
    library.save_all(learned, source_bag=source)
    return report


#: cycles a teaching run demonstrates: the second one starts at the box, as every later
#: autonomous move-to-pre-pick does, and the latest demonstration of each node is learned
TEACHING_CYCLES = 2


def teaching_runtime(task_cfg, robot, frames, teacher, **clocks):
    """The ordinary kitting runtime with ``teacher`` (a ScriptedTeacher) in place of the
    skill library, told where the box wall is; ``clocks`` go to ``runtime_from_config``
    (clock, sleep, shutdown_requested).  Run it with ``objects_total=TEACHING_CYCLES``."""
    from .kitting import KITTING_SKILLS
    from .runner import runtime_from_config

    skills = TeacherSkills(teacher, KITTING_SKILLS)
    runtime, cell, _ = runtime_from_config(task_cfg, robot, frames, skills, **clocks)
    box = frames.lookup(cell.box_frame, timeout=10.0)
    skills.context = {"wall_height": cell.box_wall_height, "box_z": float(box[2])}
    runtime.max_linear_speed = 10.0          # the teacher sets its own pace
    return runtime
