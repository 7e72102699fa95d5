"""Errors shared by the hardware protocol modules."""

from __future__ import annotations


class MalformedFrame(ValueError):  # noqa: N818 (a frame, not an error kind)
    """A frame that is not a valid message of its protocol (length, id or content)."""
