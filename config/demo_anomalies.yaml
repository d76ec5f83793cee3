# The co-worker of `make demo` (merged over config/mock_baxter.yaml through the mock's ~overlay),
# at fixed node visits (visits count re-enactments too):
# - a push on the arm while moving to the second object (accidental: re-enacted);
# - a box flap left standing where the first object crosses the wall (move-to-box, visit 0): the
#   re-enactments meet it again, so it is persistent -- the task pauses, the scripted operator
#   demonstrates lifting over it, and the learned adaptive node carries the object in;
# - the flap left standing again for the next objects (visit 3: the first object's two
#   re-enactments were visits 1 and 2; and visit 4 -- the third object's, or the second's when a
#   misread label made the first object take one more re-enactment): the critic dispatches to
#   the adaptive node by its key;
# - a push while carrying the fourth object to the box (visit 5), re-enacted.
# Left out for now: OS -- on the MuJoCo world a slipped tall bottle can topple and roll off the
# collection bin (a flat area of the table), a light box's slip is taken for a false alarm, and the
# re-pick fails either way (docs/recovery.md, "Still missing"); the pick descent's anomalies
# (node 2: HC, TC, NO), whose re-enacted descents the fixture detectors still flag again too
# often (docs/recovery.md, "Exp. 3 in the batch world").
anomalies:
  enabled: true
  scenario: list
  entries:
    - {kind: HC, node: 1, visit: 1}
    - {kind: WC, node: 4, visit: 0}
    - {kind: WC, node: 4, visit: 3}
    - {kind: WC, node: 4, visit: 4}
    - {kind: HC, node: 4, visit: 5}
