"""Estimation: the observer and its baselines as pure numerics on SensorSample -> Estimate.

SI units and ISO 8855 axes; no file, bus or clock. Imports nothing of smo_can but
:mod:`smo_can.errors`.
"""
