# /TactileSensor4/Dynamic: one reading per finger (index 0 left, 1 right).
Header header
DynamicData[] data
