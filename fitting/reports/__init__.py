"""Reports of fits and of the loop: JSON, Markdown and plots, written atomically."""

from ._loop_report import (
    loop_report as loop_report,
    write_loop_report as write_loop_report,
)
