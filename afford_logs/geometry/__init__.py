"""Geometry on numpy arrays (+ open3d): deprojection, localization, sampling, normalisation."""
