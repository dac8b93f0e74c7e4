"""Simulation: MuJoCo models of robots on terrains, presimulation and rendering."""
