"""Procedural shapes, rendered synthetic recordings, and the OpenAD pkl dataset schema."""
