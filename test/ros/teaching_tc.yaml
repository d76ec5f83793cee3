# The persistent-TC teaching rostest's world (merged over config/mock_baxter.yaml): a neighbour
# the co-worker stands where a finger of the first object's pick descends, left there
# (tc_transient: false) -- its re-enactments (pre-pick-to-pick visits 1, 2) meet it again -- and a
# close neighbour for the second object (visit 3, or 4 after a misread label); a push on the
# gripper while the learned node picks the second object (node 6, its second run): an anomaly
# during an adaptive node. Only objects the turned grasp can hold (not the 0.095 m soap box).
anomalies:
  enabled: true
  scenario: list
  tc_transient: false
  entries:
    - {kind: TC, node: 2, visit: 0}
    - {kind: TC, node: 2, visit: 3}
    - {kind: TC, node: 2, visit: 4}
    - {kind: HC, node: 6, visit: 1, params: {link: tool, force: 20.0, duration: 0.3}}
objects:
  - {name: tea_box, tag_id: 1, shape: box, size: [0.075, 0.062, 0.070], mass: 0.031, friction: 0.6}
  - {name: cracker_box, tag_id: 2, shape: box, size: [0.080, 0.060, 0.190], mass: 0.210, friction: 0.6}
  - {name: juice_bottle, tag_id: 3, shape: bottle, size: [0.079, 0.079, 0.204], mass: 1.055, friction: 0.35}
  - {name: water_bottle, tag_id: 4, shape: bottle, size: [0.065, 0.065, 0.210], mass: 0.520, friction: 0.4}
  - {name: spray_bottle, tag_id: 6, shape: bottle, size: [0.068, 0.068, 0.230], mass: 0.620, friction: 0.45}
