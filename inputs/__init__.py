"""The bundled inputs, installed as the package data of ``granlmp_inputs``: scenes
(``scenes/**/*.toml``) and the LAMMPS input (``lammps/heated_box.in``).  Read them
through :mod:`granlmp.paths`."""
