# The active node/skill: 0 idle, >0 node id, -1 anomaly handling, -2 rollback,
# -3 human demonstration, >=1000 recovery skill (as in the original stack's tag).
Header header
int32 tag
string node_name
