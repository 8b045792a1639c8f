"""Readers and writers of other codes' file formats."""
