# /TactileSensor4/StaticData: one TaxelArray per finger (index 0 left, 1 right).
Header header
TaxelArray[] taxels
