# The teaching rostest's co-worker (merged over config/mock_baxter.yaml): a box flap left standing
# where the first object crosses the wall (move-to-box visit 0) -- persistent: its two
# re-enactments (visits 1, 2) meet it again -- and again for the second object (visit 3).
anomalies:
  enabled: true
  scenario: list
  entries:
    - {kind: WC, node: 4, visit: 0}
    - {kind: WC, node: 4, visit: 3}
