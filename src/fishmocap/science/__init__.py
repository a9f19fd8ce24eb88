"""For fish biologists: poses in the field's formats, kinematics, batch runs (docs/science.md).

The modules here need the optional ``fishmocap[science]`` dependencies (movement,
sleap-io, pynwb, ndx-pose) only for the formats that use them; importing them does not.
"""
