"""The daemon: a fixed-rate loop on a python-can bus around the tick (smo_can.can.tick)."""
