"""Robot physics: the segment's kinematics (equations 1-2), its statics and its dynamics."""
