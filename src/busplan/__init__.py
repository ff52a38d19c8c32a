"""busplan."""
