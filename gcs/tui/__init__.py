"""gcs tui: the Textual operator console (textual lives only here and in gcs.cli.tui)."""
