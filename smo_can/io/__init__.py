"""Files: the logged-drive CSV, the estimate CSV, TOML, CAN log files and the state file.

Reads and writes; imports :mod:`smo_can.estimation` for the records and roles, nothing above.
"""
