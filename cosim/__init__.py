"""Co-simulation master on fmpy, fault injection, metrics, campaigns and the CLI."""
