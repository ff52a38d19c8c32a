"""Files: atomic, never-over-an-input writing; plan files read back."""
