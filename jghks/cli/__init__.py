"""Stage 8, the ``jghks`` command: the parser and error handling (:mod:`~jghks.cli.main`), what
each subcommand does (:mod:`~jghks.cli.commands`), the batch engine (:mod:`~jghks.cli.batch`,
:mod:`~jghks.cli.workers`), figures (:mod:`~jghks.cli.render`), the viewer
(:mod:`~jghks.cli.viewer`), the compile cache (:mod:`~jghks.cli.compile_cache`), exit statuses
(:mod:`~jghks.cli.exits`) and the command line's words in messages
(:mod:`~jghks.cli.messages`). Nothing is imported here, so `jghks --help` stays fast."""
