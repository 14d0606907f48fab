"""Data files shipped with :mod:`plant_models` (see ``normative_sagittal.json``)."""
