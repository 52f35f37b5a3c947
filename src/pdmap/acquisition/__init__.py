"""Acquisition: babbling schedules, session recordings, the column schema, datasets, importers."""
