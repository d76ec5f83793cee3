"""The task graph: SMACH states for nominal nodes, goal providers, the kitting graph."""
