"""The simulated world: cable/payload plant, rotors, wind, and emulated vehicle firmware."""
