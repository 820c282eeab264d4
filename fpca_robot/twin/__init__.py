"""The servo twin.

Emulated Dynamixel servos (from :mod:`hw`) bound to the MuJoCo robot (from :mod:`sim`), so
goals written over the bus move the simulated joints.
"""
