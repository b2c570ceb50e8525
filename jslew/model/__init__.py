"""The model (MODEL-SPEC sections 1-7): panel, motor, sensors, controllers, air and
drag, the vector field, parameters by name and their rules, the paper's presets, the
section 7 effects."""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._atmosphere": ("Atmosphere",),
        "._controllers": (
            "AbstractController",
            "OutputFeedback",
            "TorqueShaping",
            "controller_name",
        ),
        "._drag": ("drag_force",),
        "._model": (
            "Assembled",
            "SlewModel",
            "assemble",
        ),
        "._modes": (
            "beta_roots",
            "mode_curvatures",
            "mode_shapes",
        ),
        "._motor": ("Motor",),
        "._panel": ("Panel",),
        "._parameters": (
            "get_parameter",
            "parameter_names",
            "set_parameters",
        ),
        "._presets": (
            "CONTROLLER_NAMES",
            "paper",
            "paper_atmosphere",
            "paper_controller",
        ),
        "._sensors": ("Sensors",),
        "._vector_field": (
            "initial_state",
            "mechanical_energy",
            "recorded_outputs",
            "vector_field",
        ),
        ".effects": (
            "EFFECTS",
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
            "AddedMass",
            "Backlash",
            "BendingDrag",
            "CoulombFriction",
            "GaugeCalibration",
            "GearCompliance",
            "MotorDeadband",
            "MotorInductance",
            "PointMass",
            "PointSpring",
            "SensorOffset",
            "Signals",
            "describe_effect",
            "make_effect",
        ),
    },
)
