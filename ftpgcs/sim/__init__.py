"""Simulated vehicles and link faults, for testing the ground station without hardware."""
