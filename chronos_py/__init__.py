"""chronos-py: a lab platform for human-avatar group synchronization experiments."""

__version__ = "0.1.0"
