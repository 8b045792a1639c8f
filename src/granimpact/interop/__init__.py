"""Bridges to other simulation codes (LAMMPS data files and inputs for the same contact model)."""
