# The co-worker of `make demo` (merged over config/mock_baxter.yaml through the mock's ~overlay):
# two accidental anomalies of the paper's Exp. 3 at fixed node visits (visits count
# re-enactments too), which the recovery loop re-enacts: a push on the arm while moving to the
# second object, a push while carrying the third one to the box.
# Left out for now: OS -- on the MuJoCo world a slipped tall bottle can topple and roll off the
# collection bin (a flat area of the table), a light box's slip is taken for a false alarm, and the
# re-pick fails either way (docs/recovery.md, "Still missing"); WC (a flap left standing is persistent: it needs an adaptive node) and the
# pick descent's anomalies (node 2: HC, TC, NO), whose re-enacted descents the fixture detectors
# still flag again too often (docs/recovery.md, "Exp. 3 in the batch world").
anomalies:
  enabled: true
  scenario: list
  entries:
    - {kind: HC, node: 1, visit: 1}
    - {kind: HC, node: 4, visit: 2}
