"""Analysis of the closed loop and of traces: linear modes, ERA and its stabilisation,
MAC, the error figure, the paper's Table 3."""

from ._era import (
    EraMode as EraMode,
    EraResult as EraResult,
    StabilisationOrder as StabilisationOrder,
    choose_order as choose_order,
    era as era,
    free_decay_window as free_decay_window,
    largest_hankel as largest_hankel,
    plot_stabilisation as plot_stabilisation,
    stabilisation as stabilisation,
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
from ._table3 import (
    PAPER_TABLE3 as PAPER_TABLE3,
    EquivalentLinearisation as EquivalentLinearisation,
    SlewIdentification as SlewIdentification,
    Table3 as Table3,
    Table3Row as Table3Row,
    equivalent_linearisation as equivalent_linearisation,
    identify_slew as identify_slew,
    parameter_readings as parameter_readings,
    slew_window as slew_window,
    table3 as table3,
)
