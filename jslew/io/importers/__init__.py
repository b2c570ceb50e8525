"""Lab files in: readers of each format, units, the column mapping, the slew's start
and the rate, and the record of what was done."""

from ._convert import (
    RECORD_VERSION as RECORD_VERSION,
    ImportedTrace as ImportedTrace,
    import_trace as import_trace,
    sidecar_path as sidecar_path,
    write_imported as write_imported,
)
from ._formats import FORMATS as FORMATS, format_of as format_of, read_columns as read_columns
from ._mapping import (
    TRIGGER_CHANNELS as TRIGGER_CHANNELS,
    TraceMapping as TraceMapping,
    split_pairs as split_pairs,
)
from ._raw import (
    RawColumn as RawColumn,
    RawRecord as RawRecord,
    TraceImportError as TraceImportError,
)
from ._resample import RateChange as RateChange, rate_change as rate_change, resample as resample
from ._trigger import Onset as Onset, command_onset as command_onset, pot_onset as pot_onset
from ._units import Unit as Unit, parse_unit as parse_unit, split_header_unit as split_header_unit
