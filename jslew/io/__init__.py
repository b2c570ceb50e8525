"""Data in and out: trace files, the virtual lab, importers of lab files, atomic writes, plots."""

from ._lab import (
    LabExperiment as LabExperiment,
    LabNoise as LabNoise,
    LabRun as LabRun,
    LabTruth as LabTruth,
    lab_traces as lab_traces,
    read_lab_truth as read_lab_truth,
    write_lab as write_lab,
)
from ._traces import (
    ATMOSPHERES as ATMOSPHERES,
    CHANNELS as CHANNELS,
    CONTROLLERS as CONTROLLERS,
    Trace as Trace,
    TraceError as TraceError,
    read_trace as read_trace,
    write_trace as write_trace,
)
from .importers import (
    ImportedTrace as ImportedTrace,
    TraceImportError as TraceImportError,
    TraceMapping as TraceMapping,
    import_trace as import_trace,
    write_imported as write_imported,
)
