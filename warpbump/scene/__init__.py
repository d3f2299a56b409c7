"""Scene files: the format and its validation (`format`, plain Python) and the runner (`run`)."""
