"""Errors raised while reading scenario files."""


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the key."""
