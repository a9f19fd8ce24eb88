"""Tools for fish biologists: poses in the field's formats, swimming kinematics, reports."""
