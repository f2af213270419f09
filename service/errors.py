"""The domain's errors. Every layer may raise them; only the API maps them to HTTP statuses."""

from __future__ import annotations


class InputError(ValueError):
    """The caller's input cannot be used: a stable machine-readable ``code`` (e.g.
    ``not_equirectangular``) and a ``message`` for people."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code, self.message = code, message
