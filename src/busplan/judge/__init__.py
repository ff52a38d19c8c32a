"""The independent Cartesian judge: rebuilds the bus at densely sampled poses and measures it
against its own labelling of the scenario's polygons. Imports only busplan.core and busplan.world;
never the planner."""
