"""The wire protocol: pydantic messages (:mod:`.messages`), server records (:mod:`.records`),
key expressions (:mod:`.keys`), JSON codec (:mod:`.codec`), the messages' JSON Schema files
(:mod:`.schemas`) and Zenoh config from flags (:mod:`.zconfig`, imports zenoh; import it
explicitly)."""

from .codec import DECODE_KINDS, WireError, decode, encode
from .messages import (PROTOCOL_VERSION, Admission, TRIAL_STATES, WIRE_MODELS, X_LIMIT, AnswerAck, BallSlot,
                       ClockPing, ClockPong, ControlEvent, HandSample, Presence, QuestionnaireAnswer,
                       QuestionnairePrompt, QuestionOption, TrialState, View)
from .records import (RECORD_MODELS, AvatarState, LatencySample, PhaseEstimates, RejectedCounts, RejectedInput,
                      SlotAssignment, StateChange, TickStats, TrialConfig)

__all__ = [
    "DECODE_KINDS", "WireError", "decode", "encode", "PROTOCOL_VERSION", "TRIAL_STATES",
    "WIRE_MODELS", "X_LIMIT", "AnswerAck", "BallSlot", "ClockPing", "ClockPong", "ControlEvent",
    "HandSample", "Admission", "Presence", "QuestionnaireAnswer", "QuestionnairePrompt", "QuestionOption",
    "TrialState", "View", "RECORD_MODELS", "AvatarState", "LatencySample", "PhaseEstimates",
    "RejectedCounts", "RejectedInput", "SlotAssignment", "StateChange", "TickStats", "TrialConfig",
]
