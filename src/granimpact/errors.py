"""Exceptions of granimpact; the CLI maps them to exit codes."""


class GranimpactError(Exception):
    """Base of every error granimpact raises on purpose (catch this to catch them all)."""


class InputError(GranimpactError, ValueError):
    """Bad user input (config value out of range, unreadable file, too few data points).

    The message names the field and the allowed range. The CLI exits with code 2.
    """


class SimulationBlowup(GranimpactError, RuntimeError):
    """A simulation became unphysical (NaN, overlap over half a diameter).

    The CLI exits with code 3; the last good checkpoint is kept on disk.
    """
