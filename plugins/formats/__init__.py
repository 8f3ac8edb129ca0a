"""Mesh file formats: readers and writers."""
