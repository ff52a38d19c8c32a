"""Figures and animations (matplotlib, imported only by these modules)."""
