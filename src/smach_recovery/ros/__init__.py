"""ROS adapters: the only part of smach_recovery that imports rospy.

Each node module reads its ``~params`` once into plain values, builds library
objects from them, wires publishers/subscribers and spins; the scripts in
``scripts/`` are one call to a ``main()`` here.
"""
