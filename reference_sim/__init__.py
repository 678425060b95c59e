"""The exact event-driven engine for inelastic hard disks (numba-compiled Python)."""
