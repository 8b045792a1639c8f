"""Files: run files, bed files, checkpoints, exports and other codes' formats (h5py and text;
nothing here loads numba)."""
