"""Controllers flown in the loop: the protocol (protocol.py), the one registry of names
(registry.py), the generated controller and its ablations (proposed.py) and the baselines
(lee.py, px4_cascade.py, sharing base.py)."""
