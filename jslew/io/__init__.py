"""Data in and out: trace files, the virtual lab, importers of lab files, atomic writes, plots."""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._lab": (
            "LabExperiment",
            "LabNoise",
            "LabRun",
            "LabTruth",
            "lab_traces",
            "read_lab_truth",
            "write_lab",
        ),
        "._read": ("read_trace",),
        "._record_clock": ("ClockShift", "align_start"),
        "._traces": (
            "ATMOSPHERES",
            "CHANNELS",
            "CONTROLLERS",
            "Trace",
            "TraceError",
            "write_trace",
        ),
        ".importers": (
            "ImportedTrace",
            "TraceImportError",
            "TraceMapping",
            "import_trace",
            "write_imported",
        ),
    },
)
