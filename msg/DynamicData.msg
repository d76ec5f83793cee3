# One finger's capacitive dynamic reading.
float64 value   # mV
