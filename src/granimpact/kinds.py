"""Body kinds (the ``kind`` array of a state, bed or run file) as named constants."""

GRAIN, WALL, INTRUDER = 0, 1, 2
KIND_NAMES = ("grain", "wall", "intruder")
