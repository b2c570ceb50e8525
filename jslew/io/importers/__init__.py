"""Lab files in: readers of each format, units, the column mapping, the slew's start
and the rate, and the record of what was done."""

from ..._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._convert": (
            "RECORD_VERSION",
            "ImportedTrace",
            "import_trace",
            "sidecar_path",
            "write_imported",
        ),
        "._formats": (
            "FORMATS",
            "format_of",
            "read_columns",
        ),
        "._mapping": (
            "TRIGGER_CHANNELS",
            "TraceMapping",
            "split_pairs",
        ),
        "._raw": (
            "RawColumn",
            "RawRecord",
            "TraceImportError",
            "UnreadColumn",
        ),
        "._resample": (
            "RateChange",
            "rate_change",
            "resample",
        ),
        "._trigger": (
            "Onset",
            "command_onset",
            "pot_onset",
        ),
        "._units": (
            "Unit",
            "parse_unit",
            "split_header_unit",
        ),
    },
)
