"""Files: run files, bed files, checkpoints and exports (h5py and text; nothing here loads numba)."""
