"""sitl/app"""
