"""The exit codes of the `hybrid-drake` commands (DESIGN.md, CLI contract), one meaning each."""

EXIT_OK = 0
EXIT_EXPECT_FAILED = 1  # `run`: a check of the scenario's `expect` block failed
EXIT_FAULT = 1  # `hardware`: a safety fault latched (watchdog, non-finite command, deadlines, e-stop, bus error)
EXIT_BAD_INPUT = 2  # a bad file, key or value: one line naming the file, the key and what is allowed
EXIT_INTERNAL = 3  # an exception inside (one line; the traceback goes to error.log)
EXIT_SIGNAL_BASE = 128  # + signal number, the shell's convention (130 SIGINT, 143 SIGTERM)
