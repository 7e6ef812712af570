"""Recordings in and out: moves bytes and arrays, nothing else."""
