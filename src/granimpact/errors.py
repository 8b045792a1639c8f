"""Exceptions that the CLI maps to exit codes."""


class InputError(ValueError):
    """Bad user input (config value out of range, unreadable file, too few data points).

    The message names the field and the allowed range. The CLI exits with code 2.
    """


class SimulationBlowup(RuntimeError):
    """A simulation became unphysical (NaN, overlap over half a diameter).

    The CLI exits with code 3; the last good checkpoint is kept on disk.
    """
