"""Constraints: actuator force-speed bounds (Eq. 26) and bounds on phi (Eq. 27)."""
