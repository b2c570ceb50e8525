"""Effects the canonical model lacks (MODEL-SPEC section 7), one module each."""

from ._added_mass import (
    AddedMass as AddedMass,
)
from ._backlash import (
    Backlash as Backlash,
)
from ._base import (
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
    Signals as Signals,
)
from ._bending_drag import (
    BendingDrag as BendingDrag,
)
from ._coulomb_friction import (
    CoulombFriction as CoulombFriction,
)
from ._gauge_calibration import GaugeCalibration as GaugeCalibration
from ._gear_compliance import (
    GearCompliance as GearCompliance,
)
from ._motor_deadband import (
    MotorDeadband as MotorDeadband,
)
from ._motor_inductance import (
    MotorInductance as MotorInductance,
)
from ._point_mass import PointMass as PointMass
from ._point_spring import PointSpring as PointSpring
from ._registry import (
    EFFECTS as EFFECTS,
    describe_effect as describe_effect,
    make_effect as make_effect,
)
from ._sensor_offset import (
    SensorOffset as SensorOffset,
)
