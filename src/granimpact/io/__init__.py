"""Reading and writing files: run-file exports to other codes' formats, provenance records."""
