"""Small helpers shared by every layer: input checks, line fits, figures, JSON values."""
