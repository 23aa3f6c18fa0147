"""PX4-like software-in-the-loop UAV simulator that speaks MAVLink and flies the paper NMPC."""
