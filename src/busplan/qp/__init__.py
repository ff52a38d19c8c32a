"""Quadratic programs: the QP's structure and workspace, the exact dual active-set solver and its
compiled steps, OSQP as the alternative. Imports nothing of busplan but the kernels' registry."""
