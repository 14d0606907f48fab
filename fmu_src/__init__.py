"""Thin pythonfmu adapters (one script per FMU, each with a unique module name) and the build."""
