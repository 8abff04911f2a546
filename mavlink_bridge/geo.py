"""The local tangent plane about home (geodetic <-> local NED): `sitl.geo`, the project's one
conversion, under the name the bridge's modules import."""

from sitl.geo import Home, deg_to_e7, e7_to_deg

__all__ = ["Home", "deg_to_e7", "e7_to_deg"]
