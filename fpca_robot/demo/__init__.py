"""The main job on built-in data.

The built-in gait family generated from normative gait kinematics, and the demo pipeline
that fits, synthesizes, retargets, validates, renders and streams it.
"""
