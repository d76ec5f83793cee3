"""The anomaly labels are defined once (smach_recovery.labels) and every module uses that tuple."""

import os
import re

from smach_recovery.config import repo_root
from smach_recovery.labels import ANOMALY_LABELS, LABEL_MEANINGS, LABEL_NAMES


def test_every_label_has_a_name_and_a_meaning():
    assert ANOMALY_LABELS == ("HC", "TC", "OS", "NO", "WC")
    assert set(LABEL_NAMES) == set(LABEL_MEANINGS) == set(ANOMALY_LABELS)


def test_the_old_names_are_the_same_tuple():
    from smach_recovery.introspection.dataset import KNOWN_LABELS, normalize_label
    from smach_recovery.recovery.policy import ANOMALY_LABELS as policy_labels
    from smach_recovery.sim.anomalies import LABEL_NAMES as sim_names
    from smach_recovery.sim.config import ANOMALY_KINDS

    assert KNOWN_LABELS is ANOMALY_LABELS and policy_labels is ANOMALY_LABELS and ANOMALY_KINDS is ANOMALY_LABELS
    assert sim_names is LABEL_NAMES
    assert [normalize_label(n) for n in LABEL_NAMES.values()] == list(LABEL_NAMES)


def test_no_other_tuple_of_all_labels_in_src():
    pattern = re.compile(r'\(\s*"HC",\s*"TC",\s*"OS"')
    src = os.path.join(repo_root(), "src", "smach_recovery")
    found = []
    for root, _dirs, files in os.walk(src):
        for name in files:
            path = os.path.join(root, name)
            if name.endswith(".py") and path != os.path.join(src, "labels.py"):
                with open(path, encoding="utf-8") as handle:
                    if pattern.search(handle.read()):
                        found.append(os.path.relpath(path, src))
    assert found == [], f"a second list of the anomaly labels (import smach_recovery.labels): {found}"
