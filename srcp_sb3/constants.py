"""Defaults and choices that the ``srcp`` parsers show, in a module that imports nothing, so
that ``srcp --help`` loads no torch (``evaluation``, ``common.precision`` and ``runs`` read
them from here)."""

DEFAULT_INFERENCE_TRANSITIONS = 10_000
DEFAULT_EPISODES = 10
DEFAULT_ROUNDS = 1  # the authors' final evaluation: 7 rounds of 50 episodes

PRECISIONS = ("fp32", "bf16", "fp16")
#: What ``precision=`` accepts: a precision, or ``"auto"`` (resolved by
#: :func:`srcp_sb3.common.precision.resolve_precision`).
PRECISION_CHOICES = (*PRECISIONS, "auto")
#: ``SRCP``'s, ``RunConfig``'s and ``srcp pretrain``'s default.
DEFAULT_PRECISION = "fp32"


class RunInUseError(RuntimeError):
    """Another process is training into the same run folder."""
