"""One module per ``smo-can`` sub-command, each with ``add_subparser``."""
