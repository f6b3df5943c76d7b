"""The live and replayed 3-D view of a flight (quadlift view), on Rerun (docs/VIEW.md)."""
