"""Comparison harness: metrics, campaigns and their runner, the results store, reports and the CLI."""
