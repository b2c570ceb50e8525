"""Effects the canonical model lacks (MODEL-SPEC section 7), one module each."""

from ..._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._added_mass": ("AddedMass",),
        "._backlash": ("Backlash",),
        "._base": (
            "AbstractCommandEffect",
            "AbstractEffect",
            "AbstractElectricalEffect",
            "AbstractForceEffect",
            "AbstractMassEffect",
            "AbstractRecorderEffect",
            "AbstractSensorEffect",
            "AbstractStatefulEffect",
            "AbstractStructureEffect",
            "AbstractTransmissionEffect",
            "Signals",
        ),
        "._bending_drag": ("BendingDrag",),
        "._coulomb_friction": ("CoulombFriction",),
        "._gauge_calibration": ("GaugeCalibration",),
        "._gear_compliance": ("GearCompliance",),
        "._motor_deadband": ("MotorDeadband",),
        "._motor_inductance": ("MotorInductance",),
        "._point_mass": ("PointMass",),
        "._point_spring": ("PointSpring",),
        "._registry": (
            "EFFECTS",
            "describe_effect",
            "make_effect",
        ),
        "._sensor_offset": ("SensorOffset",),
    },
)
