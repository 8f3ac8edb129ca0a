"""Constraints: rigid segments and self-intersection avoidance."""
