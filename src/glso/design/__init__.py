"""Designs: robots built from design graphs, design files, and MJCF/URDF export."""
