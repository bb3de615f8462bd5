"""smo-can: lateral velocity and side slip estimation from ESC sensors on CAN.

Pure numerics live in :mod:`smo_can.estimation.observer` (Tseng's adaptive sliding-mode
observer), :mod:`smo_can.estimation.bank` (road bank / accelerometer bias) and
:mod:`smo_can.estimation.baselines`; SI units and ISO 8855 axes throughout.
"""

__version__ = "0.1.0"
