"""Importers: vehicles from other tools' files (FASTSim 3), translated with provenance."""
