"""Analysis of the closed loop and of traces: linear modes, ERA and its stabilisation,
MAC, the error figure, the paper's Table 3."""

from ._equivalent_linearisation import (
    EquivalentLinearisation as EquivalentLinearisation,
    equivalent_linearisation as equivalent_linearisation,
)
from ._era import (
    era as era,
)
from ._error import (
    channel_errors as channel_errors,
    error_figure as error_figure,
    nrmse as nrmse,
)
from ._linear import (
    ModalTable as ModalTable,
    Mode as Mode,
    modal_table as modal_table,
    state_matrix as state_matrix,
)
from ._mac import (
    mac as mac,
    mac_matrix as mac_matrix,
)
from ._parameter_readings import (
    parameter_readings as parameter_readings,
)
from ._realisation import (
    EraMode as EraMode,
    EraResult as EraResult,
    largest_hankel as largest_hankel,
)
from ._slew_identification import (
    SlewIdentification as SlewIdentification,
    identify_slew as identify_slew,
)
from ._stabilisation import (
    StabilisationOrder as StabilisationOrder,
    choose_order as choose_order,
    stabilisation as stabilisation,
)
from ._stabilisation_plot import (
    plot_stabilisation as plot_stabilisation,
)
from ._table3 import (
    PAPER_TABLE3 as PAPER_TABLE3,
    Table3 as Table3,
    Table3Row as Table3Row,
    table3 as table3,
)
from ._windows import (
    free_decay_window as free_decay_window,
    slew_window as slew_window,
)
