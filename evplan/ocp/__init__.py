"""Eco-driving optimal control (to come: see the eco-driving issue)."""
