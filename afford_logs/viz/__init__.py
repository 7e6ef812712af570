"""Rerun logging of recordings and predictions."""
