"""Errors shared by the hyd-rig packages."""


class StartupError(RuntimeError):
    """A node cannot start with the parameters it was given (the text says which and why)."""
