"""Reports of fits and of the loop: JSON, Markdown and plots, written atomically."""

from jslew.internal import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._loop_report": (
            "loop_report",
            "write_loop_report",
        ),
    },
)
