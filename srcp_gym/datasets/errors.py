"""Errors raised by the dataset code. All are ``ValueError`` / ``FileNotFoundError`` subclasses."""

from __future__ import annotations


class DatasetError(ValueError):
    """Base class of dataset problems that the user can fix (bad files, mismatches)."""


class DatasetNotFoundError(DatasetError, FileNotFoundError):
    """No episodes where a dataset was expected."""


class CorruptEpisodeError(DatasetError):
    """An episode file that cannot be read or is inconsistent."""


class DatasetMismatchError(DatasetError):
    """A dataset that does not fit the environment (domain, action dim, observation, look)."""


class FramesNotRenderedError(DatasetError, FileNotFoundError):
    """A pixel dataset whose frames have not been rendered (or not with these settings)."""


class CorruptEpisodeWarning(UserWarning):
    """Some episode files were skipped because they could not be read."""
