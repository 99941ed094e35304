"""Exceptions of the log layer.

Both subclass :class:`ValueError`, so a caller that only knows Python's own
exceptions still catches them; the CLI prints their message without a traceback.
"""

from __future__ import annotations

__all__ = ["LogError", "RobotConfigError"]


class RobotConfigError(ValueError):
    """ROBOT.toml is malformed, has an unknown key or a value out of range.

    The message names the field (``robot.wheel_radius``, ``wheels[1].sign``, ...)
    and, for an unknown key, lists the allowed keys.
    """


class LogError(ValueError):
    """A log cannot be used: missing column/topic/joint, empty, truncated or corrupt.

    The message names what is missing and lists what the file does have.
    """
