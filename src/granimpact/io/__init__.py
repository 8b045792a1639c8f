"""Files: run files, bed files and checkpoints (HDF5 through h5py; nothing here loads numba)."""
