"""Analysis of the closed loop and of traces: linear modes, ERA and its stabilisation,
MAC, the error figure, the paper's Table 3."""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._equivalent_linearisation": (
            "EquivalentLinearisation",
            "equivalent_linearisation",
        ),
        "._era": ("era",),
        "._error": (
            "channel_errors",
            "error_figure",
            "nrmse",
        ),
        "._linear": (
            "ModalTable",
            "Mode",
            "modal_table",
            "state_matrix",
        ),
        "._mac": (
            "mac",
            "mac_matrix",
        ),
        "._parameter_readings": ("parameter_readings",),
        "._realisation": (
            "EraMode",
            "EraResult",
            "largest_hankel",
        ),
        "._slew_identification": (
            "SlewIdentification",
            "identify_slew",
        ),
        "._stabilisation": (
            "StabilisationOrder",
            "choose_order",
            "stabilisation",
        ),
        "._stabilisation_plot": ("plot_stabilisation",),
        "._table3": (
            "PAPER_TABLE3",
            "Table3",
            "Table3Row",
            "table3",
        ),
        "._windows": (
            "free_decay_window",
            "slew_window",
        ),
    },
)
