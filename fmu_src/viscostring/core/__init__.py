"""The physics and its solvers: parameters, sine basis, excitation, constitutive laws, the Galerkin model and its time steppers (numpy + scipy; no FMI, files or plots)."""
