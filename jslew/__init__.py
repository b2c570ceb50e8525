"""jslew: a jit-compiled, differentiable JAX simulator of a slewing flexible panel.

Works in float64: importing jslew turns on `jax_enable_x64`.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._atmosphere import Atmosphere as Atmosphere
from ._controllers import (
    AbstractController as AbstractController,
    OutputFeedback as OutputFeedback,
    TorqueShaping as TorqueShaping,
    controller_name as controller_name,
)
from ._drag import drag_force as drag_force
from ._effects._added_mass import AddedMass as AddedMass
from ._effects._backlash import Backlash as Backlash
from ._effects._base import AbstractEffect as AbstractEffect, Signals as Signals
from ._effects._bending_drag import BendingDrag as BendingDrag
from ._effects._coulomb_friction import CoulombFriction as CoulombFriction
from ._effects._gauge_calibration import GaugeCalibration as GaugeCalibration
from ._effects._gear_compliance import GearCompliance as GearCompliance
from ._effects._motor_deadband import MotorDeadband as MotorDeadband
from ._effects._motor_inductance import MotorInductance as MotorInductance
from ._effects._point_mass import PointMass as PointMass
from ._effects._point_spring import PointSpring as PointSpring
from ._effects._registry import (
    EFFECTS as EFFECTS,
    describe_effect as describe_effect,
    make_effect as make_effect,
)
from ._effects._sensor_offset import SensorOffset as SensorOffset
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
from ._import import (
    ImportedTrace as ImportedTrace,
    TraceImportError as TraceImportError,
    TraceMapping as TraceMapping,
    import_trace as import_trace,
    write_imported as write_imported,
)
from ._lab import (
    LabExperiment as LabExperiment,
    LabNoise as LabNoise,
    LabRun as LabRun,
    LabTruth as LabTruth,
    lab_traces as lab_traces,
    read_lab_truth as read_lab_truth,
    write_lab as write_lab,
)
from ._linear import (
    ModalTable as ModalTable,
    Mode as Mode,
    modal_table as modal_table,
    state_matrix as state_matrix,
)
from ._mac import mac as mac, mac_matrix as mac_matrix
from ._model import Assembled as Assembled, SlewModel as SlewModel, assemble as assemble
from ._modes import (
    beta_roots as beta_roots,
    mode_curvatures as mode_curvatures,
    mode_shapes as mode_shapes,
)
from ._motor import Motor as Motor
from ._panel import Panel as Panel
from ._parameters import (
    get_parameter as get_parameter,
    parameter_names as parameter_names,
    set_parameters as set_parameters,
)
from ._presets import (
    CONTROLLER_NAMES as CONTROLLER_NAMES,
    paper as paper,
    paper_atmosphere as paper_atmosphere,
    paper_controller as paper_controller,
)
from ._sensors import Sensors as Sensors
from ._solve import (
    STATUS as STATUS,
    STATUS_MESSAGES as STATUS_MESSAGES,
    Simulation as Simulation,
    simulate as simulate,
    simulate_batch as simulate_batch,
)
from ._sweeps._config import SweepConfig as SweepConfig
from ._sweeps._distributions import draw_samples as draw_samples
from ._sweeps._run import run_sweep as run_sweep
from ._sweeps._store import read_sweep as read_sweep
from ._sweeps._summaries import sweep_function as sweep_function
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
from ._traces import (
    ATMOSPHERES as ATMOSPHERES,
    CHANNELS as CHANNELS,
    CONTROLLERS as CONTROLLERS,
    Trace as Trace,
    TraceError as TraceError,
    read_trace as read_trace,
    write_trace as write_trace,
)
from ._vector_field import (
    initial_state as initial_state,
    mechanical_energy as mechanical_energy,
    recorded_outputs as recorded_outputs,
    vector_field as vector_field,
)
