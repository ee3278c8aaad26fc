"""Session recording to MCAP: writer (periodic flush), stream reader, recovery of killed files.

See docs/recording.md for the channels and their schemas.
"""

from .reader import RecordedMessage, RecordingReader, iter_messages, read_metadata
from .recover import RecoveryReport, recover
from .writer import Recorder, Tee, schema_name

__all__ = ["Recorder", "Tee", "RecordingReader", "RecordedMessage", "iter_messages", "read_metadata",
           "recover", "RecoveryReport", "schema_name"]
