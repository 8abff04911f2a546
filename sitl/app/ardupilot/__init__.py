"""ArduCopter flies our plant: the ArduPilot SITL JSON backend (`dodeca-sitl run --autopilot
ardupilot`, docs/ardupilot.md).

`protocol` reads ArduPilot's servo datagrams and writes the JSON replies; `motors` maps its motor
outputs (dodeca-hexa order, PWM) to the paper's rotors and speed commands; `backend` serves the
plant in lockstep, one reply per frame.
"""
