"""Participant-side programs: the GUI client (:mod:`.gui`) and synthetic humans (:mod:`.synth`)."""
