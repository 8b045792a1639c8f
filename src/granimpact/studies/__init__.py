"""The paper's studies, each with its trend checks, run through the one study registry."""
