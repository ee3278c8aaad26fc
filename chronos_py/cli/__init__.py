"""Thin command-line entry points (``chronos-<verb>``)."""
