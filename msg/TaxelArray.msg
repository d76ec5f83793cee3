# One finger's 4x7 taxel grid, row-major (28 absolute pressure values, raw units).
float32[] values
