# Right electric parallel gripper state.
Header header
float64 width        # finger opening (m)
float64 max_width    # fully open (m)
bool moving
bool gripping        # fingers stopped on an object
