"""Context-manager plumbing for objects that own something to release (worlds, antennas)."""
from __future__ import annotations


class ClosesOnExit:
    """For anything with a ``close``: ``with X(...) as x:`` closes it however the block ends."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
