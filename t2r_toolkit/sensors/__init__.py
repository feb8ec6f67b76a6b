"""Sensor drivers, tactile layouts and binarisation."""
