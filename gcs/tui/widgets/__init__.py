"""Widgets of the operator console: map, fleet table, cost matrix, event log."""
