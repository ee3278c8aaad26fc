"""Replay a session recording in Rerun (``chronos-replay``) and stream a running one live
(:class:`chronos_py.replay.live.LiveRerunSink`). Entities and timelines: :mod:`.entities`."""
