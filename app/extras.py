"""Optional parts of the installation and the message when one is missing.

``citrus-planner[plot]`` brings matplotlib for ``citrus-planner plan --plot`` and
``citrus-planner reproduce``; the serving image does not have it (the core's time
parameterisation is our own compiled TOPP-RA since issue 14: nothing the core imports pulls
matplotlib in any more).
"""

from __future__ import annotations


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""

    def __init__(self, feature: str, extra: str, module: str) -> None:
        super().__init__(
            f"{feature} needs {module}, which this installation lacks: "
            f"pip install 'citrus-planner[{extra}]'"
        )
        self.feature = feature
        self.extra = extra
        self.module = module


PLOT_MODULES = frozenset({"matplotlib"})


def missing_extra(exc: ImportError, feature: str) -> MissingExtra | None:
    """``exc`` as a ``MissingExtra`` when it is (or was caused by) a missing plotting module,
    whoever imported it (our code or a library of the core), else None."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, MissingExtra):
            return seen
        name = getattr(seen, "name", None) or ""
        if isinstance(seen, ImportError) and name.split(".")[0] in PLOT_MODULES:
            return MissingExtra(feature, "plot", name.split(".")[0])
        seen = seen.__cause__
    return None
