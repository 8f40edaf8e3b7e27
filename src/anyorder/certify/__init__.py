"""Coverage verification engines and the solvers that loop counterexample -> oracle -> plan."""
