"""dodeca-sitl: software-in-the-loop simulator of a passenger coaxial dodeca-copter.

The public Python API (see the README):

    from sitl import load_params, Plant, hover_trim
    params = load_params()                   # the default airframe, params/dodeca_pav.toml
    plant = Plant(params)
    trim = hover_trim(params)                # 12 hover speeds, paper rotor order
    plant.reset((0, 0, -10), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    plant.step(trim.speed_rad_s)             # one physics tick
    print(plant.state().pos_ned_m)
"""

from sitl.errors import InputError, ParamError, SitlError
from sitl.machine import package_version
from sitl.params import Params, load_params
from sitl.physics.airframe import ARDUPILOT_MOTOR_OF_ROTOR, effectiveness_matrix, rotor_layout
from sitl.physics.plant import FailureKind, Plant, PlantState, RotorFailure
from sitl.physics.trim import Trim, hover_trim

__version__ = package_version()

__all__ = [
    "ARDUPILOT_MOTOR_OF_ROTOR",
    "FailureKind",
    "InputError",
    "ParamError",
    "Params",
    "Plant",
    "PlantState",
    "RotorFailure",
    "SitlError",
    "Trim",
    "__version__",
    "effectiveness_matrix",
    "hover_trim",
    "load_params",
    "rotor_layout",
]
