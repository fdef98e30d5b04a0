"""Cameras, poses, back-projection, fusion and structure reconstruction."""
