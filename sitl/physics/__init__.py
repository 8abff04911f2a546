"""sitl/physics: the plant (airframe, rotors and coaxial pairs, motors and ESCs, battery, rigid
body, ground, wind and turbulence, the compiled step). docs/plant.md describes its layers."""

from pathlib import Path

from sitl import jitcache

_HERE = Path(__file__).resolve().parent
# The compiled step calls functions of every module here and of sitl/rotations.py: one source
# stamp for all of them, so that an edit of any recompiles the functions that inline it.
# The step ticks the sensor models (sense.py): their sources are in the stamp too.
jitcache.share_source_stamp(
    sorted(_HERE.glob("*.py")),
    also=(_HERE.parent / "rotations.py", *sorted((_HERE / "sensors").glob("*.py"))),
)
