"""sitl/physics"""
