"""Old attribute names kept as read-only aliases that warn (issue 13: one name per quantity)."""

from __future__ import annotations

import warnings


def renamed(owner: str, old: str, new: str) -> property:
    """A read-only property ``old`` that returns attribute ``new`` with a :class:`DeprecationWarning`.

    Class attributes without an annotation are not dataclass fields, so the alias changes
    neither the constructor nor equality. The warning's text starts with ``"{owner}.{old}"``
    (``pytest -W "error:Result.v_obstacle"`` turns a leftover use into an error).
    """
    message = f"{owner}.{old} is deprecated: it is {owner}.{new}"

    def get(self):
        warnings.warn(message, DeprecationWarning, stacklevel=2)
        return getattr(self, new)

    return property(get, doc=f"Deprecated alias of :attr:`{new}` (read-only; warns).")
