"""Rigs and devices: valves, camera, the simulated and the lab rig, sampling a rig live."""
