"""The model (MODEL-SPEC sections 1-7): panel, motor, sensors, controllers, air and
drag, the vector field, parameters by name and their rules, the paper's presets, the
section 7 effects."""

from ._atmosphere import (
    Atmosphere as Atmosphere,
)
from ._controllers import (
    AbstractController as AbstractController,
    OutputFeedback as OutputFeedback,
    TorqueShaping as TorqueShaping,
    controller_name as controller_name,
)
from ._drag import (
    drag_force as drag_force,
)
from ._model import (
    Assembled as Assembled,
    SlewModel as SlewModel,
    assemble as assemble,
)
from ._modes import (
    beta_roots as beta_roots,
    mode_curvatures as mode_curvatures,
    mode_shapes as mode_shapes,
)
from ._motor import (
    Motor as Motor,
)
from ._panel import (
    Panel as Panel,
)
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
from ._sensors import (
    Sensors as Sensors,
)
from ._vector_field import (
    initial_state as initial_state,
    mechanical_energy as mechanical_energy,
    recorded_outputs as recorded_outputs,
    vector_field as vector_field,
)
from .effects import (
    EFFECTS as EFFECTS,
    AbstractCommandEffect as AbstractCommandEffect,
    AbstractEffect as AbstractEffect,
    AbstractElectricalEffect as AbstractElectricalEffect,
    AbstractForceEffect as AbstractForceEffect,
    AbstractMassEffect as AbstractMassEffect,
    AbstractRecorderEffect as AbstractRecorderEffect,
    AbstractSensorEffect as AbstractSensorEffect,
    AbstractStatefulEffect as AbstractStatefulEffect,
    AbstractStructureEffect as AbstractStructureEffect,
    AbstractTransmissionEffect as AbstractTransmissionEffect,
    AddedMass as AddedMass,
    Backlash as Backlash,
    BendingDrag as BendingDrag,
    CoulombFriction as CoulombFriction,
    GaugeCalibration as GaugeCalibration,
    GearCompliance as GearCompliance,
    MotorDeadband as MotorDeadband,
    MotorInductance as MotorInductance,
    PointMass as PointMass,
    PointSpring as PointSpring,
    SensorOffset as SensorOffset,
    Signals as Signals,
    describe_effect as describe_effect,
    make_effect as make_effect,
)
