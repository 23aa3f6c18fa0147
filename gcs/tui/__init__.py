"""gcs tui: the Textual operator console (textual is imported only in this package and gcs.cli_tui)."""
