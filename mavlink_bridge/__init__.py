"""MAVLink 2 over UDP for dodeca-sitl (filled in by the MAVLink runner issue)."""
