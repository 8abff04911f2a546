"""sitl/log"""
