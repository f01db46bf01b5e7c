"""Exit statuses of the ``jghks`` command, one definition for every subcommand (README:
"Exit status")."""

EXIT_OK = 0  # done (batch: every mesh done or skipped)
EXIT_NEEDS_REPAIR = 1  # `check`: refused as it is, usable with --repair
EXIT_FAILED = 1  # `batch`: some meshes failed, the rest is stored
EXIT_BAD_INPUT = 2  # bad input or usage (batch: usage or store error)
EXIT_INTERNAL = 3  # an eigensolver check failed, or an unexpected error
EXIT_INTERRUPTED = 130  # Ctrl-C
EXIT_TERMINATED = 143  # `batch` stopped by SIGTERM (128 + 15), after saving its index
