"""Workflows on top of both engines: parallel runs, validation, reproduction, trade-off."""
