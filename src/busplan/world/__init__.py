"""The world a plan lives in: scenarios (reference, bus, start) and labelled space (obstacle /
sweepable / drivable). Imports only busplan.core."""
