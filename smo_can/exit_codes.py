"""Process exit codes of ``smo-can`` (the systemd unit's RestartPreventExitStatus=3 relies on them)."""

EXIT_OK = 0
"""Done, or the daemon stopped cleanly (SIGTERM/SIGINT)."""
EXIT_FINDINGS = 1
"""``smo-can inspect``: the capture contradicts the mapping somewhere (the findings say
where and what to change)."""
EXIT_USAGE = 2
"""Bad command line (argparse)."""
EXIT_CONFIG = 3
"""A configuration or input file is missing or invalid (for the daemon: at start-up only;
a reload keeps the old configuration)."""
EXIT_BUS = 4
"""The daemon could not open the bus at start-up."""
EXIT_INTERNAL = 70
"""An internal error: a bug of smo-can, with its traceback (sysexits' EX_SOFTWARE; not
Python's 1, which is inspect's findings)."""
EXIT_INTERRUPTED = 130
"""Interrupted (Ctrl-C, SIGINT) in a verb that does not stop on it cleanly: the shell's
128 + SIGINT. Temporary outputs are removed, nothing half-written is left."""

MEANINGS: dict[int, str] = {
    EXIT_OK: "done",
    EXIT_FINDINGS: "the capture contradicts the mapping: see the findings",
    EXIT_USAGE: "usage: a bad command line",
    EXIT_CONFIG: "a configuration or input file missing or invalid, or an input without a "
                 "usable frame",
    EXIT_BUS: "the bus could not be opened at start-up",
    EXIT_INTERNAL: "an internal error (a bug): the traceback says where; please report it",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C): no output was left half-written",
}
"""What each code means, as a verb's --help lists it (the one text of each; which codes a
verb lists is its own: :func:`smo_can.cli.common.add_verb`)."""
DAEMON_STOPPED = "done: the daemon stopped cleanly"
"""EXIT_OK's meaning for the verbs that run the daemon (those that can return EXIT_BUS)."""

COMMON_EXITS = (EXIT_OK, EXIT_USAGE, EXIT_CONFIG)
"""What a verb that reads files returns (most verbs)."""
DAEMON_EXITS = (*COMMON_EXITS, EXIT_BUS)
"""What a verb that runs the daemon on a bus returns (run, demo)."""
